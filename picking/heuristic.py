"""The scripted policies: the change-detection heuristic (paper, Exploration Heuristics) and uniform random.

Heuristic: find objects as connected regions of the change-detection mask, pick a pixel inside one,
close the fingers across the region's short axis, and search tilts for a pose that the batch
feasibility check accepts. When no region has a feasible grasp, shift the region nearest a wall towards
the bin centre. Used for exploration during training and as a reference in evaluation.
"""

from __future__ import annotations

import cv2
import numpy as np

from picking import action_space as A
from picking.action_space import Primitive
from picking.perception import Observation
from picking.primitives import Action

MIN_REGION_CELLS = 6
PITCH_SEARCH_DEG = (0, 15, -15, 30, -30, 40, -40)
MAX_EXACT_CHECKS = 6  # candidates per region given to the exact (IK + collision) check


def object_regions(mask: np.ndarray) -> list[np.ndarray]:
    """Pixel coordinates (N, 2) of each connected object region, largest first."""
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    regions = [np.argwhere(labels == k) for k in range(1, n)]
    return sorted([r for r in regions if len(r) >= MIN_REGION_CELLS], key=len, reverse=True)


def principal_axis(pixels: np.ndarray) -> tuple[float, float, float]:
    """Angle of the long axis (about world z, in index space), and extents along long and short axes, m."""
    centred = pixels - pixels.mean(0)
    cov = centred.T @ centred / max(len(pixels) - 1, 1)
    values, vectors = np.linalg.eigh(cov)
    major = vectors[:, 1]
    angle = float(np.arctan2(major[1], major[0]))
    proj_major = centred @ major
    proj_minor = centred @ vectors[:, 0]
    extent = lambda p: float((p.max() - p.min() + 1) * A.RESOLUTION)
    return angle, extent(proj_major), extent(proj_minor)


class HeuristicPolicy:
    name = "heuristic"

    def __init__(self, validator, seed: int = 0, noise: float = 0.0, random_yaw_share: float = 0.0):
        """``noise`` (0-1) randomizes pixel choice and angles, for exploration. ``random_yaw_share`` (0-1,
        ours, training only): that share of grasps gets a uniformly random yaw, the other parameters kept,
        so a learner sees aligned and misaligned grasps of the same objects (yaw contrast)."""
        if not 0.0 <= random_yaw_share <= 1.0:
            raise ValueError(f"random_yaw_share must lie in [0, 1], got {random_yaw_share}")
        self.validator = validator
        self.rng = np.random.default_rng(seed)
        self.noise = noise
        self.random_yaw_share = float(random_yaw_share)
        self._noise, self._stuck, self._last = noise, 0, None

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self._noise, self._stuck, self._last = self.noise, 0, None

    def act(self, obs: Observation, step: int = 0, grasp_only: bool = False) -> Action:
        # An unchanged heightmap means the last action achieved nothing: explore more, so the heuristic
        # does not repeat a failing action until the episode ends.
        same = self._last is not None and np.abs(self._last - obs.heightmap[3]).max() < 0.002
        self._stuck = self._stuck + 1 if same else 0
        self._last = obs.heightmap[3].copy()
        self._noise = max(self.noise, min(1.0, 0.25 * self._stuck))
        regions = object_regions(obs.mask)
        if not regions:
            return self._random(Primitive.GRASP)
        order = self.rng.permutation(len(regions)) if self._noise > 0 else np.arange(len(regions))
        for k in order:
            action = self._grasp_region(regions[k], obs.heightmap)
            if action is not None:
                return action
        if grasp_only:
            return self._grasp_region(regions[order[0]], obs.heightmap, require_feasible=False)
        return self._shift_nearest_wall(regions, obs.heightmap)

    def _random(self, primitive: Primitive) -> Action:
        rows, cols = A.HEIGHTMAP_SHAPE
        return Action(primitive, int(self.rng.integers(rows)), int(self.rng.integers(cols)),
                      self.rng.uniform(-1, 1, A.ACTION_DIMS[primitive]), source="heuristic")

    def _pick_pixels(self, region: np.ndarray, k: int = 6) -> np.ndarray:
        """Pixels deep inside the region (far from its border), a few of them."""
        r0, c0 = region.min(0)
        patch = np.zeros(tuple(region.max(0) - region.min(0) + 3), np.uint8)
        patch[region[:, 0] - r0 + 1, region[:, 1] - c0 + 1] = 1
        depth = cv2.distanceTransform(patch, cv2.DIST_L2, 3)[region[:, 0] - r0 + 1, region[:, 1] - c0 + 1]
        weights = depth ** (4 if self._noise == 0 else 2)
        weights = weights / weights.sum()
        picks = self.rng.choice(len(region), size=min(k, len(region)), replace=False, p=weights)
        return region[picks]

    def _grasp_region(self, region: np.ndarray, heightmap: np.ndarray,
                      require_feasible: bool = True) -> Action | None:
        angle, _, minor = principal_axis(region)
        pixels = self._pick_pixels(region)
        # Fingers close along tool y, which is perpendicular to the yaw direction: yaw = long axis.
        yaw = angle + self.rng.normal(0, 0.3 * self._noise)
        if self.random_yaw_share and self.rng.uniform() < self.random_yaw_share:
            yaw = self.rng.uniform(-np.pi / 2, np.pi / 2)
        width = float(np.clip(minor + 0.03, A.GRASP_PARAMETERS[2].low, A.GRASP_PARAMETERS[2].high))
        candidates, cand_pixels = [], []
        for pitch_deg in PITCH_SEARCH_DEG:
            wrapped_yaw, _, pitch = A.wrap_yaw(yaw, 0.0, np.radians(pitch_deg))
            params = A.normalize(Primitive.GRASP, [pitch, wrapped_yaw, width])
            for p in pixels:
                candidates.append(params)
                cand_pixels.append(p)
        candidates, cand_pixels = np.array(candidates), np.array(cand_pixels)
        return self._first_feasible(Primitive.GRASP, candidates, cand_pixels, heightmap, require_feasible)

    def _first_feasible(self, primitive: Primitive, candidates: np.ndarray, pixels: np.ndarray,
                        heightmap: np.ndarray, require_feasible: bool) -> Action | None:
        """The first candidate that passes the batch check and then the exact check (arm included)."""
        ok = self.validator.batch_feasible(primitive, candidates, heightmap, pixels)
        for k in np.flatnonzero(ok)[:MAX_EXACT_CHECKS]:
            action = Action(primitive, int(pixels[k][0]), int(pixels[k][1]), candidates[k], source="heuristic")
            if self.validator.check(action, heightmap).feasible:
                return action
        if require_feasible:
            return None
        k = int(np.flatnonzero(ok)[0]) if ok.any() else 0
        return Action(primitive, int(pixels[k][0]), int(pixels[k][1]), candidates[k], source="heuristic")

    def _shift_nearest_wall(self, regions: list[np.ndarray], heightmap: np.ndarray) -> Action:
        rows, cols = A.HEIGHTMAP_SHAPE
        centre = np.array([(rows - 1) / 2, (cols - 1) / 2])

        def wall_distance(region):
            c = region.mean(0)
            return min(c[0], rows - 1 - c[0], c[1], cols - 1 - c[1])

        region = min(regions, key=wall_distance)
        c = region.mean(0)
        # Push from the wall side of the object towards the centre, fingers on the object's top.
        direction = float(np.arctan2(*(centre - c)[::-1]))  # angle of (d_row, d_col) = (d_x, d_y)
        direction += self.rng.normal(0, 0.5 * self._noise)
        distance = 0.06
        # Press on the object's side away from the wall, so the hand stays clear of the wall.
        away = (region - c) @ np.array([np.cos(direction), np.sin(direction)])
        pixels = region[np.argsort(-away)[: max(3, len(region) // 4)]]
        pixels = pixels[self.rng.choice(len(pixels), size=min(4, len(pixels)), replace=False)]
        candidates, cand_pixels = [], []
        for pitch_deg in (20, 30, 10, 0, -20, -30):
            for turn in (0.0, 0.4, -0.4):
                yaw, _, pitch = A.wrap_yaw(direction + turn, 0.0, np.radians(pitch_deg))
                params = A.normalize(Primitive.SHIFT, [0.0, pitch, yaw, distance, A.wrap_angle(direction + turn)])
                for p in pixels:
                    candidates.append(params)
                    cand_pixels.append(p)
        candidates, cand_pixels = np.array(candidates), np.array(cand_pixels)
        return self._first_feasible(Primitive.SHIFT, candidates, cand_pixels, heightmap, require_feasible=False)


class RandomPolicy:
    """Uniformly random primitive, pixel and parameters (a floor for the metrics)."""

    name = "random"

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: Observation, step: int = 0, grasp_only: bool = False) -> Action:
        prim = Primitive.GRASP if grasp_only or self.rng.uniform() < 0.5 else Primitive.SHIFT
        rows, cols = A.HEIGHTMAP_SHAPE
        return Action(prim, int(self.rng.integers(rows)), int(self.rng.integers(cols)),
                      self.rng.uniform(-1, 1, A.ACTION_DIMS[prim]), source="random")
