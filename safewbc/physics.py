"""Physical rules used in more than one place: one home for each.

The controller, the planners, the simulator gateway, the safety monitor and the metrics all ask
the same questions (is this foot loaded? which contact domain is this? has the robot fallen?);
they ask them here, so the answers cannot drift apart.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Iterable, Mapping

GRAVITY = 9.81  # m/s², as in the MuJoCo models built by `robot.loader`
LOADED_WEIGHT_SHARE = 0.05  # a foot is loaded when its normal force exceeds 5 % of the weight
FALL_BASE_HEIGHT_RATIO = 0.5  # fallen: base below half its standing height


class Domain(StrEnum):
    """Contact domain: which barriers and constraints apply (a barrier spec lists its domains)."""

    SINGLE = "single"
    DOUBLE = "double"


def domain_of(contacts: Iterable[str]) -> Domain:
    """Double support with two or more contacts, else single support."""
    return Domain.DOUBLE if len(tuple(contacts)) >= 2 else Domain.SINGLE


def weight(mass: float) -> float:
    """Weight in N of a robot of `mass` kg."""
    return GRAVITY * float(mass)


def loaded_feet(wrenches: Mapping[str, object], robot_weight: float) -> list[str]:
    """The contacts whose measured normal force (wrench[2], N) is above the load threshold, in
    the order of `wrenches`."""
    return [c for c, w in wrenches.items() if w[2] > LOADED_WEIGHT_SHARE * robot_weight]


def fall_reason(other_contacts: int, base_height: float, standing_base_height: float) -> str | None:
    """Why the robot counts as fallen, or None: a floor contact on a body that is not a foot, or
    the base below `FALL_BASE_HEIGHT_RATIO` of its standing height."""
    if other_contacts > 0:
        return f"{other_contacts} floor contact(s) on non-foot bodies"
    if base_height < FALL_BASE_HEIGHT_RATIO * standing_base_height:
        return (
            f"base at {base_height:.3f} m, below {FALL_BASE_HEIGHT_RATIO:g} x its standing height "
            f"{standing_base_height:.3f} m"
        )
    return None
