"""The scripted policies: the change-detection heuristic (paper, Exploration Heuristics) and uniform random.

Heuristic: find objects as connected regions of the change-detection mask, pick a pixel inside one,
close the fingers across the region's short axis (or its long axis, when that fits the hand), and search
tilts for a pose that the batch feasibility check and then the exact check accept. When no region has a
feasible grasp, search shifts (ours, after the paper's "feasible orientations for a given translation"):
start pixels on the object, the hand's long side parallel to the walls it touches, tilted away from them,
pushed away from them, until the exact check accepts one. Used for exploration during training and as a
reference in evaluation.

What the wall census (``benchmarks/wall_census.py``) showed and the search follows: next to a wall only
poses with the hand's 20 cm housing parallel to the wall and tilted 20-40 degrees away from it pass
validation; a straight push towards the bin centre from the object's far side is always rejected.
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np

from picking import action_space as A
from picking.action_space import Primitive
from picking.perception import Observation
from picking.primitives import Action

MIN_REGION_CELLS = 6
PITCH_SEARCH_DEG = (0, 15, -15, 30, -30, 40, -40)
MAX_EXACT_CHECKS = 10  # grasp candidates per region given to the exact (IK + collision) check
GRASP_PIXELS = 8  # start pixels per region the grasp search tries
# Shift search (ours): tilts about the finger axis (pitch) in the order tried, both signs; rolls; turns of
# the push away from the walls' normal; push lengths. A rolling rod moves about a third of the push.
SHIFT_PITCH_DEG = (25, 30, 15, 0)
SHIFT_ROLL_DEG = (0, 15, -15, 30, -30)  # rolling the housing's long axis lets it reach along a wall
SHIFT_TURNS = (0.0, 0.35, -0.35)
SHIFT_DISTANCES = (0.10, 0.06)
MAX_SHIFT_EXACT_CHECKS = 40  # per region: shifts at walls pass the batch check far more often than the exact one
# m between an object and a wall below which a shift pushes away from that wall: a rod along a wall is only
# graspable ~10 cm from it (the fingers close across it, so the 20 cm housing points at the wall).
WALL_NEAR = 0.10
SAMPLED_CANDIDATES = 800  # uniformly sampled parameter sets per primitive when the searches find nothing
SAMPLED_EXACT_CHECKS = 15
CORNER = 0.01  # m: walls this much farther than the nearest one still count as near (a corner)


def object_regions(mask: np.ndarray) -> list[np.ndarray]:
    """Pixel coordinates (N, 2) of each connected object region, largest first."""
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    regions = [np.argwhere(labels == k) for k in range(1, n)]
    return sorted([r for r in regions if len(r) >= MIN_REGION_CELLS], key=len, reverse=True)


def principal_axis(pixels: np.ndarray) -> tuple[float, float, float]:
    """Angle of the long axis (about world z, in index space), and extents along long and short axes, m."""
    centred = pixels - pixels.mean(0)
    cov = centred.T @ centred / max(len(pixels) - 1, 1)
    _, vectors = np.linalg.eigh(cov)  # eigenvalues ascending: the last vector is the long axis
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
            return (self._sampled(Primitive.GRASP, regions, obs.heightmap)
                    or self._grasp_region(regions[order[0]], obs.heightmap, require_feasible=False))
        shift, unchecked = self._shift_nearest_wall(regions, obs.heightmap, obs.mask)
        # A sampled grasp rarely holds, but it beats an action that validation rejects (nothing moves then).
        return (shift or self._sampled(Primitive.SHIFT, regions, obs.heightmap)
                or self._sampled(Primitive.GRASP, regions, obs.heightmap) or unchecked)

    def propose_shift(self, obs: Observation, regions: list[np.ndarray] | None = None) -> Action | None:
        """The shift the heuristic makes when no grasp is feasible: the targeted search, then sampled
        parameters; None when no shift passes the exact check."""
        regions = object_regions(obs.mask) if regions is None else regions
        if not regions:
            return None
        return (self._shift_nearest_wall(regions, obs.heightmap, obs.mask)[0]
                or self._sampled(Primitive.SHIFT, regions, obs.heightmap))

    def _random(self, primitive: Primitive) -> Action:
        rows, cols = A.HEIGHTMAP_SHAPE
        return Action(primitive, int(self.rng.integers(rows)), int(self.rng.integers(cols)),
                      self.rng.uniform(-1, 1, A.ACTION_DIMS[primitive]), source="heuristic")

    def _pick_pixels(self, region: np.ndarray, k: int = GRASP_PIXELS) -> np.ndarray:
        """Pixels deep inside the region (far from its border), a few of them."""
        r0, c0 = region.min(0)
        patch = np.zeros(tuple(region.max(0) - region.min(0) + 3), np.uint8)
        patch[region[:, 0] - r0 + 1, region[:, 1] - c0 + 1] = 1
        depth = cv2.distanceTransform(patch, cv2.DIST_L2, 3)[region[:, 0] - r0 + 1, region[:, 1] - c0 + 1]
        weights = depth ** (4 if self._noise == 0 else 2)
        weights = weights / weights.sum()
        picks = self.rng.choice(len(region), size=min(k, len(region)), replace=False, p=weights)
        return region[picks]

    def candidates(self, obs: Observation, grasp_only: bool = False,
                   max_shifts: int = 400) -> list[tuple[Primitive, np.ndarray, np.ndarray]]:
        """What the searches would consider, unchecked: per object region its grasp candidates and (unless
        ``grasp_only``) up to ``max_shifts`` of its shift candidates, as (primitive, normalized parameters
        (N, dims), pixels (N, 2)). For a learned critic to rank (``HybridSACConfig.heuristic_candidates``)."""
        out = []
        for region in object_regions(obs.mask):
            out.append((Primitive.GRASP, *self._grasp_candidates(region)))
            if not grasp_only:
                params, pixels = self._shift_candidates(region, obs.mask)
                if len(params) > max_shifts:
                    keep = self._head_and_spread(np.arange(len(params)), max_shifts)
                    params, pixels = params[keep], pixels[keep]
                out.append((Primitive.SHIFT, params, pixels))
        return out

    def _grasp_region(self, region: np.ndarray, heightmap: np.ndarray,
                      require_feasible: bool = True) -> Action | None:
        candidates, cand_pixels = self._grasp_candidates(region)
        return self._first_feasible(Primitive.GRASP, candidates, cand_pixels, heightmap, require_feasible)

    def _grasp_candidates(self, region: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grasp parameter sets (normalized) and pixels for one region, in the order to try them."""
        angle, major, minor = principal_axis(region)
        pixels = self._pick_pixels(region)
        # Fingers close along tool y, which is perpendicular to the yaw direction: yaw = long axis.
        yaw = angle + self.rng.normal(0, 0.3 * self._noise)
        if self.random_yaw_share and self.rng.uniform() < self.random_yaw_share:
            yaw = self.rng.uniform(-np.pi / 2, np.pi / 2)
        low, high = A.GRASP_PARAMETERS[2].low, A.GRASP_PARAMETERS[2].high
        # Across the short axis first; across the long one too when it fits (a cube at a wall can only be
        # taken with the fingers closing along the wall, whichever axis the mask's noise calls the long one).
        options = [(yaw, float(np.clip(minor + 0.03, low, high)))]
        if major + 0.02 <= high:
            options.append((yaw + np.pi / 2, float(np.clip(major + 0.03, low, high))))
        candidates, cand_pixels = [], []
        for pitch_deg in PITCH_SEARCH_DEG:
            for option_yaw, width in options:
                wrapped_yaw, _, pitch = A.wrap_yaw(option_yaw, 0.0, np.radians(pitch_deg))
                params = A.normalize(Primitive.GRASP, [pitch, wrapped_yaw, width])
                for p in pixels:
                    candidates.append(params)
                    cand_pixels.append(p)
        return np.array(candidates), np.array(cand_pixels)

    def _first_feasible(self, primitive: Primitive, candidates: np.ndarray, pixels: np.ndarray,
                        heightmap: np.ndarray, require_feasible: bool,
                        max_checks: int = MAX_EXACT_CHECKS) -> Action | None:
        """The first candidate that passes the batch check and then the exact check (arm included; those the
        reachability map rejects are not given to it)."""
        ok = np.flatnonzero(self.validator.batch_feasible(primitive, candidates, heightmap, pixels))
        if len(ok) > max_checks:
            ok = self._head_and_spread(ok, max_checks)
        actions = [Action(primitive, int(pixels[k][0]), int(pixels[k][1]), candidates[k], source="heuristic")
                   for k in ok]
        found = self.validator.first_feasible(actions, heightmap)
        if found is not None:
            return found
        if require_feasible:
            return None
        k = int(ok[0]) if len(ok) else 0
        return Action(primitive, int(pixels[k][0]), int(pixels[k][1]), candidates[k], source="heuristic")

    def _head_and_spread(self, items: np.ndarray, n: int) -> np.ndarray:
        """``n`` of ``items``: the first half in the order given (the preferred ones), the rest drawn at random
        from what follows; neighbours in a candidate order share a pose and mostly fail the same way."""
        head = n // 2
        return np.concatenate([items[:head], self.rng.choice(items[head:], n - head, replace=False)])

    def _shift_nearest_wall(self, regions: list[np.ndarray], heightmap: np.ndarray,
                            mask: np.ndarray) -> tuple[Action | None, Action]:
        """A feasible shift of the region nearest a wall, away from the walls it is near (the regions are
        tried nearest-wall first) or None, and the first candidate unchecked (what the heuristic returns
        when nothing at all is feasible)."""
        unchecked = None
        for region in sorted(regions, key=lambda r: _wall_gaps(r).min()):
            candidates, pixels = self._shift_candidates(region, mask)
            action = self._first_feasible(Primitive.SHIFT, candidates, pixels, heightmap, require_feasible=True,
                                          max_checks=MAX_SHIFT_EXACT_CHECKS)
            if action is not None:
                return action, unchecked
            if unchecked is None:
                unchecked = Action(Primitive.SHIFT, int(pixels[0][0]), int(pixels[0][1]), candidates[0],
                                   source="heuristic")
        return None, unchecked

    def _sampled(self, primitive: Primitive, regions: list[np.ndarray], heightmap: np.ndarray) -> Action | None:
        """Last resort before an infeasible action (ours): uniformly sampled parameters at object pixels,
        as the wall census samples them, the first that passes both checks. Objects leaning on a wall or
        on each other take poses that the targeted searches do not cover."""
        pixels = np.vstack(regions)
        picks = pixels[self.rng.integers(len(pixels), size=SAMPLED_CANDIDATES)]
        params = self.rng.uniform(-1.0, 1.0, size=(SAMPLED_CANDIDATES, A.ACTION_DIMS[primitive]))
        return self._first_feasible(primitive, params, picks, heightmap, require_feasible=True,
                                    max_checks=SAMPLED_EXACT_CHECKS)

    def _shift_candidates(self, region: np.ndarray, occupied: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shift parameter sets (normalized) and start pixels for one region, in the order to try them.
        ``occupied`` is the whole object mask (gap pixels must be free of every object)."""
        rows, cols = A.HEIGHTMAP_SHAPE
        c = region.mean(0)
        gaps = _wall_gaps(region)
        # Inward normals (row, col) of the walls near the object: -x, +x, -y, +y walls.
        normals = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
        near = (gaps < WALL_NEAR) & (gaps <= gaps.min() + CORNER)
        # Angles of the near walls' inward normals: a push away from a wall, and the yaw that puts the housing's
        # long side along it (a yaw is the same for the housing's two ends).
        wall_angles = [float(np.arctan2(n[1], n[0])) for n in normals[near]]
        centre = np.array([(rows - 1) / 2, (cols - 1) / 2])
        to_centre = float(np.arctan2(*(centre - c)[::-1]))
        if not near.any():  # nothing at a wall: towards the bin centre, as before
            directions = [to_centre]
        else:
            away = normals[near].sum(0)
            directions = [float(np.arctan2(away[1], away[0]))]
            if near.sum() > 1:  # a corner: along each wall's normal too
                directions += wall_angles
            if min(abs(A.wrap_angle(to_centre - d)) for d in directions) > 0.3:
                directions.append(to_centre)  # near the end of a wall, diagonally out of the corner zone
        # Once there is a gap between the object and its wall wide enough for the fingers, start in the gap
        # and push the object's side: a push moves it the whole distance, a drag on its top only part of it
        # (a rod rolls under the hand).
        gap_starts = _gap_pixels(region, normals[near], occupied)
        tilts = [(pitch_deg, sign) for pitch_deg in SHIFT_PITCH_DEG for sign in ((1, -1) if pitch_deg else (1,))]
        jitter = self.rng.normal(0, 0.5 * self._noise)
        candidates, cand_pixels = [], []
        for base in directions:
            base += jitter
            # Start pixels spread over the object, from its side away from the walls (where the hand fits)
            # to its middle; one of each quantile of the projection on the push direction.
            along = (region - c) @ np.array([np.cos(base), np.sin(base)])
            order = np.argsort(-along)
            starts = gap_starts + list(region[order[np.unique((np.array([0.1, 0.25, 0.4, 0.6])
                                                                * (len(order) - 1)).astype(int))]])
            rows_ = []  # (yaw before wrapping, roll, pitch, distance, direction), in the order tried
            for distance, (pitch_deg, sign), roll_deg, turn in itertools.product(
                    SHIFT_DISTANCES, tilts, SHIFT_ROLL_DEG, SHIFT_TURNS):
                direction = A.wrap_angle(base + turn)
                # yaw = push direction: the housing's long side faces the push (and runs along the wall it is
                # leaving); or, for the straight push, parallel to a near wall.
                yaws = [direction] + [w for w in wall_angles if abs(np.sin(w - direction)) > 0.3 and turn == 0.0]
                rows_ += [(y, np.radians(roll_deg), sign * np.radians(pitch_deg), distance, direction) for y in yaws]
            params = _shift_params(np.array(rows_))
            candidates.append(np.repeat(params, len(starts), axis=0))
            cand_pixels.append(np.tile(np.array(starts), (len(params), 1)))
        return np.concatenate(candidates), np.concatenate(cand_pixels)


def _shift_params(rows: np.ndarray) -> np.ndarray:
    """Normalized shift parameters of (yaw, roll, pitch, distance, direction) rows (N, 5), all at once."""
    yaw, roll, pitch, distance, direction = rows.T
    yaw, roll, pitch = A.wrap_yaws(yaw, roll, pitch)
    return A.normalize(Primitive.SHIFT, np.stack([roll, pitch, yaw, distance, direction], 1))


GAP_MIN_WALL = 0.02  # m from the wall a gap start pixel keeps (the tilted fingertips need it)
GAP_FROM_OBJECT = 3  # cells between a gap start pixel and any object (z is read over +-2 cells)


def _gap_pixels(region: np.ndarray, inward: np.ndarray, occupied: np.ndarray, k: int = 2) -> list[np.ndarray]:
    """Up to ``k`` start pixels per near wall between the region and that wall, clear of every object and
    GAP_MIN_WALL from the wall; none where the gap is too narrow. ``inward`` holds the walls' inward normals."""
    rows, cols = A.HEIGHTMAP_SHAPE
    free = cv2.dilate(occupied.astype(np.uint8), np.ones((2 * GAP_FROM_OBJECT + 1,) * 2, np.uint8)) == 0
    keep = int(np.ceil(GAP_MIN_WALL / A.RESOLUTION))
    out = []
    for n in inward:
        step = -np.asarray(n, dtype=np.int64)  # towards the wall
        found = []
        for offset in range(GAP_FROM_OBJECT + 1, 12):
            p = region + offset * step
            p = p[(p[:, 0] >= keep) & (p[:, 0] < rows - keep) & (p[:, 1] >= keep) & (p[:, 1] < cols - keep)]
            p = p[free[p[:, 0], p[:, 1]]] if len(p) else p
            if len(p):
                found = p
                break
        if len(found):
            along = found @ np.array([-step[1], step[0]])  # position along the wall
            order = np.argsort(along)
            out += [found[order[i]] for i in np.unique(np.linspace(0.3, 0.7, k) * (len(order) - 1)).astype(int)]
    return out


def _wall_gaps(region: np.ndarray) -> np.ndarray:
    """Distances (m) from a region's outermost pixels to the -x, +x, -y, +y walls."""
    rows, cols = A.HEIGHTMAP_SHAPE
    lo, hi = region.min(0), region.max(0)
    return A.RESOLUTION * np.array([lo[0], rows - 1 - hi[0], lo[1], cols - 1 - hi[1]], dtype=np.float64)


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
