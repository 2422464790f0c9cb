# One image for every safewbc service (sim, wbc, planner, safety_monitor) and the Zenoh router.
#
#   docker build -f deploy/Dockerfile -t safewbc .        (build context: the repository root)
#
# Headless: nothing is rendered, so no GL libraries are needed. The robot model (Unitree G1 URDF
# and meshes) comes from the example-robot-data wheel installed with the project; nothing is
# downloaded at run time.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# Only what the package needs (pyproject.toml packages: safewbc, services, schemas). Copying these
# paths rather than `.` keeps a local .venv, out/ and benchmark results out of the build.
# setup.py builds the compiled parts where the image has a C++ compiler; this slim base has none,
# so the image runs their pure-Python twins (safewbc/control/compiled.py). A build stage with a
# compiler must set SAFEWBC_CXX_ARCH to a target every host of the image has (e.g. x86-64-v2).
COPY pyproject.toml setup.py constraints.txt /tmp/src/
COPY safewbc /tmp/src/safewbc
COPY services /tmp/src/services
COPY schemas /tmp/src/schemas

# Non-editable install into the image's site-packages, every dependency at the version
# constraints.txt locks (the same set as the README's install), then drop the sources: the
# services run from the installed packages (`python -m services.<name>`, console script `safewbc`).
# The `unitree` extra (Cyclone DDS) is in: the gateway can drive a G1 (`--gateway unitree-g1`) and
# the image can run the stand-in (`safewbc robot-sim g1`).
RUN pip install -c /tmp/src/constraints.txt "/tmp/src[unitree]" \
    && rm -rf /tmp/src \
    && useradd --create-home --uid 1000 --shell /usr/sbin/nologin safewbc \
    && mkdir -p /config /logs /deploy/zenoh \
    && chown safewbc:safewbc /logs

USER safewbc
WORKDIR /home/safewbc

# No ENTRYPOINT: compose (or `docker run IMAGE <command>`) gives the full command, e.g.
#   python -m services.wbc --stack /config/run.json --zenoh-config /deploy/zenoh/client.json5
#   safewbc router --listen tcp/0.0.0.0:7447
#   safewbc report /logs/run.mcap --out /logs/report
CMD ["safewbc", "--help"]
