"""The parameter sets the greedy decision's searches score with the critic (``HybridSACPolicy``): the critic
search's fixed grid, the orientation search (the actor's pose in other tilts and yaws), the sampled search's draws;
and the pixel rankings and feasibility masks of the greedy fallback, which the learner's exploration shares."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from picking import action_space as A
from picking.action_space import Primitive
from picking.primitives import Action

if TYPE_CHECKING:
    from .algorithm import HybridSAC

_GRIDS: dict[tuple[Primitive, bool], np.ndarray] = {}
CANDIDATES = 48  # top-Q pixels per primitive given to the batch feasibility check
EXACT_CHECKS = 24  # best batch-feasible candidates given to the exact check, in order of Q
SEARCH_PIXELS = 8  # distinct best-ranked pixels per primitive for the critic and orientation searches
SEARCH_SPACING = 3  # cells (L1) between the pixels of one search
SHIFT_GRID_ROLLS_DEG = (15, -15, 30, -30)  # shift_grid_rolls: rolls at +-25 degrees of pitch, 8 cm pushes
# stuck_draws "leaning" (ours): draws at pixels within LEAN_REACH of a wall lean away from it
LEAN_REACH = 0.06  # m from the wall's inner face
LEAN_YAW_SPREAD = math.radians(20)  # the closing axis this far off the wall's direction, at most
LEAN_TILT = (0.35, 1.0)  # the tilt away from the wall, as shares of the primitive's pitch limit
LEAN_PUSH_SPREAD = math.radians(60)  # a shift pushes this far off the wall's inward normal, at most
INWARD_NORMALS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])  # walls at x-, x+, y-, y+ (bin frame)


# A critic search candidate's place in the order, compared field by field (smallest first):
SEARCH_KEY = (
    "like_failed",  # a pose like one that failed this episode: last, whatever the critic says
    "unlikely",  # a grasp below grasp_success_floor by Phi_1
    "off_objects",  # a pixel off the preferred (object) pixels
    "neg_gain",  # -(Phi_1 gain its predicted outcome gives) for shifts with shift_lookahead, else 0
    "neg_rank",  # -(Phi_0, or Phi_1 for grasps with grasp_ranking "phi1")
    "tie",  # a random tie-break
)


def search_order(candidates: dict[str, np.ndarray]) -> np.ndarray:
    """Indices of one primitive's critic search candidates (an array per SEARCH_KEY field) in their order."""
    return np.lexsort([candidates[field] for field in reversed(SEARCH_KEY)])


def primitive_order(candidates: dict[str, np.ndarray], after_shifts: bool) -> tuple:
    """The key a primitive goes to the exact check by (smallest first): its best candidate's SEARCH_KEY with
    Phi_0 (``q``) in place of the rank and, unless ``after_shifts`` (unlikely grasps after the shifts), as
    if no grasp were unlikely."""
    fields = {**candidates, "neg_rank": -candidates["q"]}
    if not after_shifts:
        fields["unlikely"] = np.zeros_like(candidates["unlikely"])
    best = search_order(fields)[0]
    return tuple(fields[field][best].item() for field in SEARCH_KEY)


def search_grid(primitive: Primitive, shift_rolls: bool = False) -> np.ndarray:
    """Normalized parameter grid of the critic search. Grasp: 8 yaws x 5 pitches x 2 widths. Shift: 8 push
    directions x hand yaw along / across the push x 5 pitches x 2 distances, no roll; with ``shift_rolls``
    (ours) also rolled: the same directions and yaws x pitch +-25 x SHIFT_GRID_ROLLS_DEG, 8 cm (a rolled
    housing reaches along a wall where an upright one meets it)."""
    primitive = Primitive(primitive)
    shift_rolls = shift_rolls and primitive == Primitive.SHIFT
    if (primitive, shift_rolls) not in _GRIDS:
        rows = []
        if primitive == Primitive.GRASP:
            for yaw in np.linspace(-np.pi / 2, np.pi / 2, 8, endpoint=False):
                for pitch in np.radians([0, 15, -15, 30, -30]):
                    for width in (0.05, 0.08):
                        rows.append([pitch, yaw, width])
        else:
            for direction in np.linspace(-np.pi, np.pi, 8, endpoint=False):
                for turn in (0.0, np.pi / 2):
                    for pitch_deg in (0, 20, -20, 30, -30):
                        yaw, roll, pitch = A.wrap_yaw(direction + turn, 0.0, np.radians(pitch_deg))
                        for distance in (0.05, 0.08):
                            rows.append([roll, pitch, yaw, distance, direction])
                    for pitch_deg in (25, -25) if shift_rolls else ():
                        for roll_deg in SHIFT_GRID_ROLLS_DEG:
                            yaw, roll, pitch = A.wrap_yaw(direction + turn, np.radians(roll_deg), np.radians(pitch_deg))
                            rows.append([roll, pitch, yaw, 0.08, direction])
        _GRIDS[primitive, shift_rolls] = np.array([A.normalize(primitive, np.array(r)) for r in rows])
    return _GRIDS[primitive, shift_rolls]


def actor_draws(maps: dict, where: np.ndarray, uniform: np.ndarray, rng, draws: str) -> np.ndarray:
    """``stuck_draws`` (ours): the sampled search's parameters at ``where`` drawn from the actor's squashed
    Gaussian there (``"actor"``), or its first half so and the rest ``uniform`` (``"mixed"``)."""
    k = len(where) if draws == "actor" else len(where) // 2
    mean = maps["mean"][0].numpy()[:, where[:k, 0], where[:k, 1]].T
    std = np.exp(maps["log_std"][0].numpy()[:, where[:k, 0], where[:k, 1]].T)
    return np.vstack([np.tanh(mean + std * rng.standard_normal(mean.shape)), uniform[k:]])


def leaning_draws(primitive: Primitive, where: np.ndarray, uniform: np.ndarray, rng) -> np.ndarray:
    """``stuck_draws: leaning`` (ours): the sampled search's second half of draws at pixels within LEAN_REACH
    of a wall (one of them at random in a corner) hold the hand as it fits there: the closing axis along the
    wall (yaw within LEAN_YAW_SPREAD), tilted away from it (pitch LEAN_TILT of its limit) and for a shift
    pushing away from it (within LEAN_PUSH_SPREAD); their other parameters, and every other draw, stay
    ``uniform``. At the stuck states of 30 held-out episodes close to the walls, uniform draws passed the
    batch check 0.5 % of the time, and those that then passed the exact check mostly so (docs/decisions.md)."""
    primitive, out = Primitive(primitive), np.array(uniform, dtype=np.float64, copy=True)
    x, y = A.pixel_to_xy(where[:, 0], where[:, 1])
    half_x, half_y = A.BIN_INNER_SIZE[0] / 2, A.BIN_INNER_SIZE[1] / 2
    near = np.stack([x + half_x, half_x - x, y + half_y, half_y - y], 1) < LEAN_REACH
    near[: len(where) - len(where) // 2] = False  # the first half stays uniform
    lean = np.flatnonzero(near.any(1))
    if not len(lean):
        return out
    wall = np.where(near[lean], rng.random((len(lean), 4)), -1.0).argmax(1)
    normal = np.arctan2(INWARD_NORMALS[wall, 1], INWARD_NORMALS[wall, 0])
    values = A.denormalize(primitive, out[lean])
    yaw_i, (roll_i, pitch_i) = A.YAW_INDEX[primitive], A.ROLL_PITCH_INDEX[primitive]
    # yaw = normal: the closing axis (tool y) along the wall and a positive pitch leaning the hand (up its
    # tool axis) towards the normal; wrap_yaws turns that into the parameters' half of the yaws
    yaw = normal + rng.uniform(-LEAN_YAW_SPREAD, LEAN_YAW_SPREAD, len(lean))
    pitch = A.PARAMETERS[primitive][pitch_i].high * rng.uniform(*LEAN_TILT, len(lean))
    roll = values[:, roll_i] if roll_i is not None else np.zeros(len(lean))
    values[:, yaw_i], roll, values[:, pitch_i] = A.wrap_yaws(yaw, roll, pitch)
    if roll_i is not None:
        values[:, roll_i] = roll
    if primitive == Primitive.SHIFT:
        direction = normal + rng.uniform(-LEAN_PUSH_SPREAD, LEAN_PUSH_SPREAD, len(lean))
        direction_i = [q.name for q in A.PARAMETERS[primitive]].index("direction")
        values[:, direction_i] = (direction + math.pi) % (2 * math.pi) - math.pi
    out[lean] = A.normalize(primitive, values)
    return out


def orientation_variants(primitive: Primitive, normalized: np.ndarray) -> list[np.ndarray]:
    """The actor's parameters with other tilts and yaws (normalized), the actor's own first."""
    physical = A.denormalize(primitive, normalized)
    yaw_i, (roll_i, pitch_i) = A.YAW_INDEX[primitive], A.ROLL_PITCH_INDEX[primitive]
    out = [np.asarray(normalized, dtype=np.float64)]
    for d_yaw in (0.0, np.pi / 4, -np.pi / 4, np.pi / 2):
        for pitch in np.radians([0, 15, -15, 30, -30]):
            v = physical.copy()
            yaw, roll, pitch_w = A.wrap_yaw(v[yaw_i] + d_yaw, v[roll_i] if roll_i is not None else 0.0, pitch)
            v[yaw_i], v[pitch_i] = yaw, pitch_w
            if roll_i is not None:
                v[roll_i] = roll
            out.append(A.normalize(primitive, v))
    return out


def orientation_search(agent, validator, heightmap: np.ndarray, t: int, ranked: list, grasp_only: bool,
                       maps: dict) -> Action | None:
    """The actor's pose with other tilts and yaws (:func:`orientation_variants`) at the SEARCH_PIXELS best of
    ``ranked`` ((q, primitive, row, col)), the feasible one the critic values most; None when none passes."""
    pixels_by_primitive: dict[Primitive, list[tuple[int, int]]] = {}
    for _, p, r, c in ranked:
        chosen = pixels_by_primitive.setdefault(p, [])
        if len(chosen) < SEARCH_PIXELS and all(abs(r - r2) + abs(c - c2) > SEARCH_SPACING for r2, c2 in chosen):
            chosen.append((r, c))
    candidates = []  # (q, primitive, row, col, params)
    for p, pixels in pixels_by_primitive.items():
        if grasp_only and p == Primitive.SHIFT:
            continue
        actor = maps[p]["action"][0].numpy()
        base = [actor[:, r, c] for r, c in pixels]
        params, where, origin = [], [], []
        for (r, c), a in zip(pixels, base):
            for k, variant in enumerate(orientation_variants(p, a)):
                params.append(variant)
                where.append((r, c))
                origin.append("actor" if k == 0 else "grid")  # the actor's own, then fixed tilts and yaws
        params, where, origin = np.array(params), np.array(where), np.array(origin, object)
        ok = validator.batch_feasible(p, params, heightmap, where, half_turn=agent.config.batch_half_turn)
        if not ok.any():
            continue
        params, where, origin = params[ok], where[ok], origin[ok]
        q = agent.critic_values(maps[p]["embedding"], p, t, where, params)
        candidates += [(float(v), p, int(rc[0]), int(rc[1]), a, str(src))
                       for v, rc, a, src in zip(q, where, params, origin)]
    candidates.sort(key=lambda item: -item[0])
    return validator.first_feasible([Action(p, r, c, a.astype(np.float64), q_value=q_value, source=src)
                                     for q_value, p, r, c, a, src in candidates[:EXACT_CHECKS]], heightmap)


def pixel_ranking(q: np.ndarray, preferred: np.ndarray | None) -> np.ndarray:
    """Flat pixel indices, preferred pixels first, each group by descending Q."""
    if preferred is None:
        return np.argsort(-q.ravel(), kind="stable")
    return np.lexsort((-q.ravel(), ~preferred.ravel()))


def feasibility_masks(agent: HybridSAC, validator, heightmap: np.ndarray, t: int,
                      grasp_only: bool = False, candidates: int = CANDIDATES,
                      preferred: np.ndarray | None = None, maps: dict | None = None) -> tuple[dict, dict]:
    """Greedy maps of step network ``t`` and {Primitive: (H, W) bool} masks: True where one of the
    ``candidates`` best-ranked pixels (``preferred`` ones first, then by Q) passes the batch check with
    its own parameters (everything else False)."""
    maps = agent.predict_maps(heightmap, t=t) if maps is None else maps
    masks = {}
    for p in (Primitive.GRASP, Primitive.SHIFT):
        q = maps[p]["q"][0].numpy()
        mask = np.zeros(q.shape, bool)
        if not (grasp_only and p == Primitive.SHIFT):
            flat = pixel_ranking(q, preferred)[:candidates]
            pixels = np.stack(np.unravel_index(flat, q.shape), 1)
            params = maps[p]["action"][0].numpy()[:, pixels[:, 0], pixels[:, 1]].T
            ok = validator.batch_feasible(p, params, heightmap, pixels, half_turn=agent.config.batch_half_turn)
            mask[pixels[ok, 0], pixels[ok, 1]] = True
        masks[p] = mask
    return maps, masks


def ranked_feasible(maps: dict, masks: dict, preferred: np.ndarray | None) -> list[tuple[float, Primitive, int, int]]:
    """(q, primitive, row, col) of every pixel its mask passes, preferred (object) pixels of either primitive
    first, then by descending Q: the one ranking of the greedy fallback and the learner's exploration."""
    ranked = []
    for p, mask in masks.items():
        q = maps[p]["q"][0].numpy()
        ranked += [(float(q[r, c]), p, int(r), int(c)) for r, c in np.argwhere(mask)]
    ranked.sort(key=lambda item: (preferred is not None and not preferred[item[2], item[3]], -item[0]))
    return ranked
