"""Robots behind the gateway: the backends the gateway core (`services/sim`) drives."""

from .backend import GatewayBackend, RobotSilent
from .mujoco_backend import MujocoBackend


def _unitree_g1(stack, cfg, desc, robot):
    from .unitree_backend import for_run

    return for_run(stack, cfg, desc, robot)


# StackConfig.gateway -> backend factory (stack, run config, description, model)
BACKENDS = {"mujoco": MujocoBackend.for_run, "unitree-g1": _unitree_g1}

__all__ = ["BACKENDS", "GatewayBackend", "MujocoBackend", "RobotSilent"]
