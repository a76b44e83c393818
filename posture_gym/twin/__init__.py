"""The MuJoCo twin: the robot on a real foot, the foot's limits, the push and controllers replayed in it."""

from posture_gym.twin.foot import SLIP_M, TIP_DEG, cop_margin
from posture_gym.twin.mjcf import TwinSettings, twin_mjcf
from posture_gym.twin.push import IMPULSE_PULSE_S, push_in_twin
from posture_gym.twin.replay import OUTCOMES, TwinTrial, replay_in_twin
from posture_gym.twin.simulator import Contact, MuJoCoTwin, check_control_step

__all__ = [
    "IMPULSE_PULSE_S",
    "OUTCOMES",
    "SLIP_M",
    "TIP_DEG",
    "Contact",
    "MuJoCoTwin",
    "TwinSettings",
    "TwinTrial",
    "check_control_step",
    "cop_margin",
    "push_in_twin",
    "replay_in_twin",
    "twin_mjcf",
]
