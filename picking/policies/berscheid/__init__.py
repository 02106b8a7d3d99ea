"""Berscheid et al. (IROS 2019) baseline: discrete planar grasps and fixed-length shifts scored per pixel
by fully convolutional networks, the shift rewarded by the grasp network's improvement nearby."""

from .algorithm import (
    POLICY_FORMAT,
    REPLAY_FORMAT,
    BerscheidLearner,
    BerscheidPolicy,
    BerscheidReplay,
    load_berscheid_policy,
)
from .configuration import BerscheidConfig, DiscreteActions, bf16_supported
from .model import BerscheidNetworks, ClassFCN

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
