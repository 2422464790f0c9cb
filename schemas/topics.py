"""Topic registry: Zenoh key expressions -> message model, with the robot name in every key.

safewbc/<robot>/<topic>          e.g. safewbc/g1/state
safewbc/<robot>/alive/<service>  liveliness tokens
"""

from __future__ import annotations

from dataclasses import dataclass

from pydantic import BaseModel

from . import messages as m

PREFIX = "safewbc"


@dataclass(frozen=True)
class Topic:
    name: str
    model: type[BaseModel]
    publisher: str
    rate: str
    robot_clock: bool = False  # header.t is robot time, nondecreasing per sender (checked on receipt)
    # a periodic stream whose next sample supersedes the last: in realtime, a congested receiver (a
    # hung monitor) loses samples instead of blocking the sender (the loop never waits on a slow peer)
    periodic: bool = False
    # never worth blocking its sender for, in any mode (a service's log records, sent from inside
    # its control loop): dropped under congestion instead (counted as gaps by the logger)
    lossy: bool = False


TOPICS: dict[str, Topic] = {
    t.name: t
    for t in [
        Topic("state", m.RobotState, "sim", "control rate (500 Hz default)", robot_clock=True, periodic=True),
        Topic("references", m.TaskReferences, "planner", "one per state", robot_clock=True, periodic=True),
        Topic("command", m.TorqueCommand, "wbc", "one per state", robot_clock=True, periodic=True),
        Topic("diagnostics", m.WbcDiagnostics, "wbc", "one per state", robot_clock=True, periodic=True),
        Topic("safety/status", m.SafetyStatus, "safety_monitor", "50 Hz", robot_clock=True, periodic=True),
        Topic("safety/estop", m.EStop, "safety_monitor", "on violation", robot_clock=True),
        Topic(
            "gateway/status",
            m.GatewayStatus,
            "sim",
            "10 Hz and on mode change",
            robot_clock=True,
            periodic=True,
        ),
        Topic("gateway/rearm", m.Rearm, "operator", "on demand"),
        Topic("events", m.ServiceEvent, "any", "on lifecycle change"),
        Topic("log", m.LogRecord, "any", "per log record (capped per service)", lossy=True),
        Topic("config", m.RunConfigMsg, "safety_monitor", "once per run, first in the log"),
        Topic("cmd_vel", m.VelocityCommand, "operator", "on demand"),
    ]
}


def _check_robot(robot: str) -> str:
    if not robot or any(c in robot for c in "/*$?#") or robot != robot.strip():
        raise ValueError(f"invalid robot name for a key expression: {robot!r}")
    return robot


def key(robot: str, topic: str) -> str:
    return f"{PREFIX}/{_check_robot(robot)}/{topic}"


def liveliness_key(robot: str, service: str) -> str:
    return f"{PREFIX}/{_check_robot(robot)}/alive/{service}"


def topic_of_key(robot: str, key_expr: str) -> Topic | None:
    prefix = f"{PREFIX}/{robot}/"
    if not key_expr.startswith(prefix):
        return None
    return TOPICS.get(key_expr[len(prefix) :])
