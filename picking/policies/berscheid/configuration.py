"""Hyperparameters and the discrete action space of the Berscheid et al. (IROS 2019) baseline.

Berscheid, Rühr, Kröger, "Robot Learning of Shifting Objects for Grasping in Cluttered Environments"
(IROS 2019) and "Improving Data Efficiency of Self-supervised Learning for Robotic Grasping" (ICRA 2019):
planar (top-down) grasps and shifts on a discrete action space, each scored per pixel by a fully
convolutional network.

Discrete actions and how they map onto this project's primitives (:mod:`picking.action_space`):

* grasp class ``k = yaw_index * len(grasp_widths) + width_index``: yaw ``-pi/2 + yaw_index * pi / yaw_bins``
  (16 bins over [-90, 90) deg), opening ``grasp_widths[width_index]``, pitch 0 (top-down);
* shift class ``k`` (direction index): push direction ``-pi + k * 2 pi / shift_directions``, roll = pitch = 0,
  yaw = the direction (wrapped into [-pi/2, pi/2) with the hand's half-turn symmetry; the hand's broad side
  faces the push), distance ``shift_distance`` (3 cm), fingers closed.

:class:`DiscreteActions` holds the normalized parameter table of every class and maps parameters back to
the nearest class (roll and pitch of foreign actions are ignored).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from picking import action_space as A
from picking.action_space import Primitive
from picking.policies.numerics import bf16_supported, config_from_dict, linear_schedule
from picking.typed_yaml import check_fields, spec


@dataclasses.dataclass
class BerscheidDecisionConfig:
    """The fields a greedy decision of the baseline reads (``--decisions`` and ``--set policy.FIELD`` set
    them at evaluation); :class:`BerscheidConfig` adds its action space, exploration, networks and training."""

    # --- decision rule ---
    grasp_threshold: float = spec(0.5, low=0.0, high=1.0)  # shift when the best feasible grasp probability is below this
    act_on_objects: bool = spec(True)  # ours: rank pixels of the change-detection mask (+margin) before the rest
    object_margin_cells: int = spec(1, low=0, high=20)  # cells the mask is grown by for that ranking
    exact_checks: int = spec(8, low=1)  # grasps per decision given to the exact (IK + collision) check (those the map passes)
    shift_exact_checks: int = spec(40, low=1)  # the same for shifts: at walls they pass the batch check far more often than the
    #                               exact one (the heuristic's budget too)
    max_candidates: int = spec(8192, low=1)  # stop searching for a feasible candidate after this many
    # --- the generic rules of a greedy decision (ours, the same as hybrid SAC's; none consults the heuristic) ---
    tabu: bool = spec(True)  # an action that changed nothing near it is not repeated until the scene there changes
    failed_pose_memory: bool = spec(True)  # poses like a failed action's (seen in the mask) go last for the episode
    stuck_exact_checks: int = spec(64, low=0)  # when nothing passes within exact_checks: this many more exact checks down
    #                               the whole map's score order, both primitives, before issuing a grasp the env
    #                               rejects (0: issue it at once, Berscheid et al.'s rule)

    def __post_init__(self) -> None:
        check_fields(self)  # the rules declared with the fields (spec)


@dataclasses.dataclass
class BerscheidConfig(BerscheidDecisionConfig):
    # --- discrete action space (Berscheid et al.: 16 rotations x 3 gripper widths; shifts in directions) ---
    yaw_bins: int = 16  # grasp yaw classes over [-90, 90) deg
    grasp_widths: tuple[float, ...] = (0.04, 0.06, 0.08)  # m, finger opening classes
    shift_directions: int = 8  # push directions over [-180, 180) deg
    shift_distance: float = 0.03  # m, fixed push length
    # --- shift reward and candidate search ---
    shift_window: int = 6  # cells: shift reward = change of max grasp prob. within +-window of the shift pixel
    shift_reward_feasible_only: bool = True  # ours: that max only over batch-feasible grasps (walls matter here)
    candidate_chunk: int = 512  # candidates per batch feasibility call while searching in score order
    # --- exploration (training only) ---
    epsilon_start: float = 1.0  # probability of a uniformly random feasible action at env step 0
    epsilon_end: float = 0.1  # reached after epsilon_decay_steps and kept
    epsilon_decay_steps: int = 2000  # env steps of the linear decay
    explore_top_k: int = 5  # otherwise sample among the k best feasible actions (their "Top-5"; 1: greedy)
    explore_shift_probability: float = 0.1  # an exploratory step shifts with this probability (else the rule)
    explore_on_mask: bool = True  # ours: random actions at pixels of the change-detection mask when it has any
    # --- networks ---
    channels: tuple[int, ...] = (16, 32, 64)  # U-Net widths at 1, 1/2 and 1/4 resolution
    use_color: bool = True  # RGB + height input; False: height only (Berscheid used depth only)
    rgb_mean: float = 0.5
    rgb_std: float = 0.25
    height_offset: float = 0.0  # m
    height_scale: float = 0.05  # m
    # --- optimisation ---
    lr: float = 3e-4  # Adam, both networks
    weight_decay: float = 1e-5  # L2 on the weights (Adam weight_decay)
    batch_size: int = spec(16, low=1)
    min_grasps: int = 16  # grasp transitions before update() starts
    min_shifts: int = 8  # shift transitions before the shift network trains
    balanced_sampling: bool = True  # half successes / half failures (shift: reward > 0 vs <= 0)
    flip_augmentation: bool = True  # random mirror / half-turn of the scene with the classes remapped
    replay_capacity: int = 10000  # transitions (~24 KB each)
    # --- numerics ---
    use_bf16: bool | None = None  # bf16 autocast; None: only if the CPU supports it natively
    channels_last: bool = True
    device: str = "cpu"

    def __post_init__(self) -> None:
        check_fields(self)  # the rules declared with the fields (spec)
        self.grasp_widths = tuple(float(w) for w in self.grasp_widths)
        self.channels = tuple(int(c) for c in self.channels)
        low, high = A.GRASP_PARAMETERS[2].low, A.GRASP_PARAMETERS[2].high
        if not self.grasp_widths or any(not low - 1e-9 <= w <= high + 1e-9 for w in self.grasp_widths):
            raise ValueError(f"grasp_widths must lie in [{low}, {high}] m, got {self.grasp_widths}")
        dlow, dhigh = A.SHIFT_PARAMETERS[3].low, A.SHIFT_PARAMETERS[3].high
        if not dlow - 1e-9 <= self.shift_distance <= dhigh + 1e-9:
            raise ValueError(f"shift_distance must lie in [{dlow}, {dhigh}] m, got {self.shift_distance}")
        if self.yaw_bins < 1 or self.shift_directions < 1:
            raise ValueError("yaw_bins and shift_directions must be >= 1")
        if len(self.channels) != 3:
            raise ValueError(f"channels needs 3 widths, got {self.channels}")

    @property
    def grasp_classes(self) -> int:
        return self.yaw_bins * len(self.grasp_widths)

    @property
    def shift_classes(self) -> int:
        return self.shift_directions

    def classes(self, primitive: Primitive) -> int:
        return self.grasp_classes if Primitive(primitive) == Primitive.GRASP else self.shift_classes

    def epsilon(self, env_step: int) -> float:
        return linear_schedule(env_step, self.epsilon_start, self.epsilon_end, self.epsilon_decay_steps)

    def resolved_bf16(self) -> bool:
        return bf16_supported() if self.use_bf16 is None else bool(self.use_bf16)

    def to_dict(self) -> dict[str, Any]:
        """Plain values only (tuples as lists), so it loads with ``torch.load(weights_only=True)``."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BerscheidConfig:
        return config_from_dict(cls, data)


class DiscreteActions:
    """Normalized parameters of every discrete class, and the way back from parameters to a class."""

    def __init__(self, config: BerscheidConfig):
        self.config = config
        self.yaws = -math.pi / 2 + np.arange(config.yaw_bins) * math.pi / config.yaw_bins
        self.widths = np.asarray(config.grasp_widths, dtype=np.float64)
        self.directions = -math.pi + np.arange(config.shift_directions) * 2 * math.pi / config.shift_directions
        grasp = []
        for yaw in self.yaws:
            for width in self.widths:
                grasp.append(A.normalize(Primitive.GRASP, [0.0, yaw, width]))
        shift = []
        for direction in self.directions:
            yaw, roll, pitch = A.wrap_yaw(direction)
            shift.append(A.normalize(Primitive.SHIFT, [roll, pitch, yaw, config.shift_distance, direction]))
        self.params = {Primitive.GRASP: np.array(grasp), Primitive.SHIFT: np.array(shift)}

    # ----- class -> physical values / normalized parameters
    def grasp_values(self, k: int) -> tuple[float, float]:
        """(yaw rad, width m) of grasp class k."""
        n = len(self.widths)
        return float(self.yaws[k // n]), float(self.widths[k % n])

    def to_params(self, primitive: Primitive, k: int) -> np.ndarray:
        return self.params[Primitive(primitive)][int(k)].copy()

    # ----- normalized parameters -> nearest class
    def grasp_class(self, yaw: float, width: float) -> int:
        yaw, _, _ = A.wrap_yaw(float(yaw))
        step = math.pi / self.config.yaw_bins
        yaw_index = int(round((yaw + math.pi / 2) / step)) % self.config.yaw_bins  # +90 deg wraps onto -90
        width_index = int(np.argmin(np.abs(self.widths - float(width))))
        return yaw_index * len(self.widths) + width_index

    def shift_class(self, direction: float) -> int:
        step = 2 * math.pi / self.config.shift_directions
        return int(round((A.wrap_angle(float(direction)) + math.pi) / step)) % self.config.shift_directions

    def class_of(self, primitive: Primitive, params: np.ndarray) -> int:
        """Nearest class of an action's normalized parameters (roll and pitch are ignored)."""
        primitive = Primitive(primitive)
        values = A.denormalize(primitive, np.asarray(params, dtype=np.float64)[: A.ACTION_DIMS[primitive]])
        if primitive == Primitive.GRASP:
            return self.grasp_class(values[1], values[2])
        return self.shift_class(values[4])

    # ----- symmetries of the scene (for augmentation)
    def transform_classes(self, primitive: Primitive, flip_rows: bool, flip_cols: bool) -> np.ndarray:
        """Class permutation when the scene is mirrored along rows (x -> -x) and/or columns (y -> -y).

        A mirror maps an angle theta (direction (cos, sin) in (x, y)) onto the angle of (sx cos, sy sin);
        both flips together are a half turn, under which the symmetric hand's yaw class is unchanged.
        """
        sx, sy = (-1.0 if flip_rows else 1.0), (-1.0 if flip_cols else 1.0)
        mirror = lambda a: math.atan2(sy * math.sin(a), sx * math.cos(a))
        primitive = Primitive(primitive)
        if primitive == Primitive.GRASP:
            out = [self.grasp_class(mirror(self.grasp_values(k)[0]), self.grasp_values(k)[1])
                   for k in range(self.config.grasp_classes)]
        else:
            out = [self.shift_class(mirror(d)) for d in self.directions]
        return np.asarray(out, dtype=np.int64)


# ``--decisions`` (see ``hybrid_sac.configuration.DECISION_MODES``): the baseline takes nothing from the
# heuristic, so "networks" is its shipped decision; "paper" is Berscheid et al.'s greedy rule alone.
DECISION_FIELDS = tuple(f.name for f in dataclasses.fields(BerscheidDecisionConfig))
DECISION_MODES: dict[str, dict[str, Any]] = {
    "shipped": {},
    "networks": {},
    "paper": {"tabu": False, "failed_pose_memory": False, "stuck_exact_checks": 0},
}
