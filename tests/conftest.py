import pytest

from safewbc.robot.description import load_description


@pytest.fixture(scope="session")
def g1_desc():
    return load_description("g1")
