"""Berscheid et al. (IROS 2019) baseline: discrete planar grasps and fixed-length shifts scored per pixel
by fully convolutional networks, the shift rewarded by the grasp network's improvement nearby."""

from .algorithm import BerscheidLearner
from .configuration import BerscheidConfig, DiscreteActions, bf16_supported
from .decision import POLICY_FORMAT
from .model import BerscheidNetworks, ClassFCN
from .policy import BerscheidPolicy, load_berscheid_policy
from .replay import REPLAY_FORMAT, BerscheidReplay

__all__ = [
    "POLICY_FORMAT",
    "REPLAY_FORMAT",
    "BerscheidConfig",
    "BerscheidLearner",
    "BerscheidNetworks",
    "BerscheidPolicy",
    "BerscheidReplay",
    "ClassFCN",
    "DiscreteActions",
    "bf16_supported",
    "load_berscheid_policy",
]
