"""safewbc: safe whole-body task-space control for humanoid robots (Paredes & Hereid).

The objects to run the controller on your own loop (imported on first use, so a process that
needs only part of the library does not load the solver or the simulator):

    load_description(name_or_path) -> RobotDescription     the robot (YAML, e.g. "g1")
    RobotModel(desc)                                        Pinocchio model: M, h, Jacobians, CoM
    WholeBodyController(desc, robot=, barriers=)            state + References -> torques (eq. 16)
    References, TaskReference                               what a planner decides per tick
    MujocoSimulator(desc, robot.model, dt, friction)        torque-actuated MuJoCo model
    make_config(scenario, ["key=value"]), EXPERIMENTS       the paper's experiments
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import version

__version__ = version("safewbc")

_API = {
    "load_description": "safewbc.robot.description",
    "RobotDescription": "safewbc.robot.description",
    "RobotModel": "safewbc.robot.model",
    "WholeBodyController": "safewbc.control.controller",
    "ControlOutput": "safewbc.control.controller",
    "References": "safewbc.control.references",
    "TaskReference": "safewbc.control.references",
    "MujocoSimulator": "safewbc.sim.mujoco_sim",
    "make_config": "safewbc.experiments",
    "EXPERIMENTS": "safewbc.experiments",
}
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        return getattr(import_module(_API[name]), name)
    raise AttributeError(f"module 'safewbc' has no attribute {name!r}")
