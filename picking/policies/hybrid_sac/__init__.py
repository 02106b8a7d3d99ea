"""Hybrid SAC policy of Feldman et al. (ICRA 2022): per-pixel SAC actor + pixel-wise Q maps, two primitives."""

from .algorithm import POLICY_FORMAT, TRAINING_FORMAT, Decision, HybridSAC
from .configuration import HybridSACConfig, bf16_supported
from .files import load_policy, load_training_state, save_policy, save_training_state
from .layers import PixelEncoder, PointwiseMLP, ResBlock
from .model import FCN, HybridPolicyNetworks, squashed_gaussian
from .processing import augment_batch, draw_rotations, rotate_actions, rotate_heightmaps, rotate_masks, rotate_pixels
from .replay import ReplayMemory

__all__ = [
    "FCN",
    "POLICY_FORMAT",
    "TRAINING_FORMAT",
    "Decision",
    "HybridPolicyNetworks",
    "HybridSAC",
    "HybridSACConfig",
    "PixelEncoder",
    "PointwiseMLP",
    "ReplayMemory",
    "ResBlock",
    "augment_batch",
    "bf16_supported",
    "draw_rotations",
    "load_policy",
    "load_training_state",
    "rotate_actions",
    "rotate_heightmaps",
    "rotate_masks",
    "rotate_pixels",
    "save_policy",
    "save_training_state",
    "squashed_gaussian",
]
