"""Where the arm can put the hand: a precomputed map for the batch check.

The batch check (:meth:`picking.validation.Validator.batch_feasible`) tests hand, fingers and camera against
the bin and the heightmap, but not the arm: most candidates the exact check then rejects fail for the arm
(no IK within the joint limits at the target, or a joint jump on the lift). This map answers that part ahead
of time. For every cell of a grid over the TCP target (x, y over the bin, z above the floor) and the
gripper's orientation (roll, pitch, yaw over the full turn, so the hand's half-turn branch is a lookup too)
it stores two answers of :meth:`Validator.arm_path`, the exact check's own IK, joint limits and continuity
test: whether the arm has a joint path through the primitive's waypoints at that pose (pre-pose, target and,
for a grasp, the lift), and whether on that path the arm's links touch nothing of the cell (its collision
queries, for the links only). Hand, fingers and camera against the walls and the objects are the batch
check's. A shift's push is not in the map (it depends on distance and direction); the lookup tests hand,
camera and fingers against the walls at its end instead. A lookup accepts a candidate when, among the
nearest cell and the cells beside it in x and y, one has a joint path and one has the links clear: both end
within a centimetre or two, finer than the grid. The map also stores joint 7's angle at the target;
:meth:`Validator.reachable` poses the sixth link with it (the links after it are rigid with the hand) and
tests its points against the walls like the batch check's: the link that meets the near wall most.

The map only orders and prunes candidates: a candidate it rejects is not given to the exact check, and
the exact check stays the final word before anything moves. Its false-accept and false-reject rates
against the exact check are measured by ``benchmarks/reachability_rates.py``.

Built once per cell and cached: the file name is a hash of everything the answers depend on (the
collision geometry of cell and robot at their poses, the IK model's joint limits and TCP, the check's
constants and the grid), so a change of the cell's model or geometry rebuilds it automatically. Shipped
maps live in ``models/reachability/``, built ones in ``$PICKING_CACHE`` (default
``~/.cache/picking/reachability``). ``PICKING_REACHABILITY=off`` switches the map off.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import os
import sys
from pathlib import Path

import numpy as np
from pydrake.all import Role, RotationMatrix

from picking import action_space as A
from picking import atomic
from picking.action_space import Primitive
from picking.primitives import LIFT_HEIGHT, Plan, plan_at
from picking.scenario import MODELS_DIR

FORMAT = 5  # bump when the meaning of a cell changes
SAME_BRANCH = 0.6  # rad: joint-7 angles of neighbouring cells closer than this are on one IK branch
SHIPPED_DIR = MODELS_DIR / "reachability"


def cache_dir() -> Path:
    return Path(os.environ.get("PICKING_CACHE", Path.home() / ".cache" / "picking")) / "reachability"


@dataclasses.dataclass(frozen=True)
class ReachGrid:
    """Cell centres of the map: TCP target in the bin frame (x, y, m) and above the table (z, m), gripper
    angles (rad) per primitive. Lookups take the nearest cell (yaw wraps around the full turn)."""

    # finer near the walls, where the arm's links meet them
    x: tuple[float, ...] = (-0.14, -0.12, -0.10, -0.07, -0.03, 0.01, 0.05, 0.09, 0.12, 0.14)
    y: tuple[float, ...] = tuple(np.linspace(-0.19, 0.19, 10).round(4))
    z: tuple[float, ...] = (0.013, 0.04, 0.08, 0.14)
    yaw: tuple[float, ...] = tuple(np.linspace(-np.pi, np.pi, 24, endpoint=False).round(6))
    grasp_pitch: tuple[float, ...] = tuple(np.radians([-40, -20, 0, 20, 40]).round(6))
    shift_roll: tuple[float, ...] = tuple(np.radians([-30, 0, 30]).round(6))
    shift_pitch: tuple[float, ...] = tuple(np.radians([-30, 0, 30]).round(6))
    descent_samples: int = 1  # IK samples between target and pre-pose (the exact check uses 4)

    def angles(self, primitive: Primitive) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(rolls, pitches) of a primitive's cells."""
        if Primitive(primitive) == Primitive.GRASP:
            return (0.0,), self.grasp_pitch
        return self.shift_roll, self.shift_pitch

    def shape(self, primitive: Primitive) -> tuple[int, ...]:
        rolls, pitches = self.angles(primitive)
        return len(self.x), len(self.y), len(self.z), len(rolls), len(pitches), len(self.yaw)


def _nearest(values: np.ndarray, centres: tuple[float, ...]) -> np.ndarray:
    c = np.asarray(centres)
    return np.abs(np.asarray(values)[..., None] - c).argmin(-1)


def _nearest_yaw(yaw: np.ndarray, centres: tuple[float, ...]) -> np.ndarray:
    c = np.asarray(centres)
    d = np.angle(np.exp(1j * (np.asarray(yaw)[..., None] - c)))  # wrapped difference
    return np.abs(d).argmin(-1)


class ReachabilityMap:
    """Per primitive over :meth:`ReachGrid.shape`: ``path`` (bool: the arm has a joint path through the
    cell's waypoints), ``clear`` (bool: on it the arm's links touch nothing of the cell) and ``q7`` (float32:
    joint 7 at the target, NaN without a path)."""

    def __init__(self, grid: ReachGrid, path: dict[Primitive, np.ndarray], clear: dict[Primitive, np.ndarray],
                 key: str, q7: dict[Primitive, np.ndarray] | None = None):
        self.grid, self.path, self.clear, self.key = grid, path, clear, key
        self.q7 = q7 if q7 is not None else {p: np.full(a.shape, np.nan, np.float32) for p, a in path.items()}

    def branches(self, primitive: Primitive, roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray,
                 p_target_bin: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per yaw branch of the hand (as given, then turned half a turn about the tool axis): (ok, q7), each
        (N,). ``ok``: among the nearest cell and the cells beside it in x and y, one has a joint path and
        one has the arm's links clear (the grid is coarser than where a link meets a wall or the joint path
        ends, and a rejected candidate is not checked at all, so only a neighbourhood without a single good
        cell rejects). ``q7``: joint 7 at the target (:meth:`_q7`).
        ``p_target_bin`` (N, 3): x, y in the bin frame, z above the table."""
        g, prim = self.grid, Primitive(primitive)
        rolls, pitches = g.angles(prim)
        ix, iy, iz = (_nearest(p_target_bin[:, k], c) for k, c in enumerate((g.x, g.y, g.z)))
        fx, fy = _fraction(p_target_bin[:, 0], g.x), _fraction(p_target_bin[:, 1], g.y)  # for q7, both branches
        out = []
        # The half turn about the tool axis: (roll, pitch, yaw) -> (-roll, -pitch, yaw + pi).
        for sign, turn in ((1.0, 0.0), (-1.0, np.pi)):
            ir, ip = _nearest(sign * np.asarray(roll), rolls), _nearest(sign * np.asarray(pitch), pitches)
            branch_yaw = np.asarray(yaw) + turn
            iw = _nearest_yaw(branch_yaw, g.yaw)
            path, clear = np.zeros(len(ix), bool), np.zeros(len(ix), bool)
            for dx, dy in itertools.product((-1, 0, 1), repeat=2):
                jx, jy = np.clip(ix + dx, 0, len(g.x) - 1), np.clip(iy + dy, 0, len(g.y) - 1)
                path |= self.path[prim][jx, jy, iz, ir, ip, iw]
                clear |= self.clear[prim][jx, jy, iz, ir, ip, iw]
            q7 = self._q7(prim, (ix, iy, iz, ir, ip), fx, fy, sign * np.asarray(pitch), branch_yaw)
            out.append((path & clear, q7))
        return out

    def _q7(self, prim, nearest, fx, fy, pitch, yaw) -> np.ndarray:
        """Joint 7 at the target: interpolated multilinearly in x, y, pitch and yaw between the 16 cells
        around the candidate, over those with a path on one IK branch (within SAME_BRANCH of the heaviest
        one's) when they hold at least half of the weight; else the nearest cell's, interpolated in yaw alone
        where its two yaw neighbours agree. The nearest cell alone was off by 2-20 degrees, enough for the
        sixth link to meet the near wall unseen (joint 7 turns by ~25 degrees from one pitch cell to the next).
        ``nearest``: the nearest cell's (ix, iy, iz, ir, ip); ``fx``, ``fy``: :func:`_fraction` of x and y."""
        g, table = self.grid, self.q7[prim]
        ix, iy, iz, ir, ip = nearest
        fp = _fraction(pitch, g.angles(prim)[1])
        n_yaw = len(g.yaw)
        u = (np.angle(np.exp(1j * (yaw - g.yaw[0]))) % (2 * np.pi)) / (2 * np.pi / n_yaw)  # yaw in cells
        lo = np.floor(u).astype(int) % n_yaw
        fw = (lo, (lo + 1) % n_yaw, u - np.floor(u))
        corners, weights = [], []
        for cx, cy, cp, cw in itertools.product((0, 1), repeat=4):
            corners.append(table[fx[cx], fy[cy], iz, ir, fp[cp], fw[cw]])
            weights.append(np.prod([f[2] if c else 1.0 - f[2] for f, c in ((fx, cx), (fy, cy), (fp, cp), (fw, cw))],
                                   axis=0))
        corners, weights = np.array(corners), np.array(weights)  # (16, N)
        # The corners on the IK branch of the heaviest one with a path; the weights of the others (no path,
        # or another branch) shared out among them, when they hold at least half of the weight.
        finite = np.isfinite(corners)
        heaviest = np.where(finite, weights, -1.0).argmax(0)
        reference = np.take_along_axis(corners, heaviest[None], 0)[0]
        same = finite & (np.abs(np.where(finite, corners, np.inf) - reference) < SAME_BRANCH)
        share = np.where(same, weights, 0.0).sum(0)
        with np.errstate(invalid="ignore", divide="ignore"):
            blended = (np.where(same, corners * weights, 0.0).sum(0) / share).astype(np.float32)
        t = fw[2].astype(np.float32)
        a, b = table[ix, iy, iz, ir, ip, fw[0]], table[ix, iy, iz, ir, ip, fw[1]]
        near = np.where(t < 0.5, a, b)
        yaw_only = np.isfinite(a) & np.isfinite(b) & (np.abs(a - b) < SAME_BRANCH)
        return np.where(share >= 0.5, blended, np.where(yaw_only, a + t * (b - a), near))


def _fraction(values: np.ndarray, centres: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(index of the centre at or below each value, the next one's, fraction of the way there), clamped to
    the grid; on an axis of one centre, both indices are that centre's."""
    c = np.asarray(centres)
    if len(c) == 1:
        zero = np.zeros(np.shape(values), int)
        return zero, zero, np.zeros(np.shape(values))
    v = np.clip(np.asarray(values, float), c[0], c[-1])
    i = np.clip(np.searchsorted(c, v, side="right") - 1, 0, len(c) - 2)
    return i, i + 1, (v - c[i]) / (c[i + 1] - c[i])


def cell_key(validator, grid: ReachGrid) -> str:
    """Hash of what the map's answers depend on: every proximity geometry of the cell and robot (shape and
    pose in the world at the default posture), the IK model (joint limits, TCP at the ready posture),
    the exact check's constants and the grid."""
    from picking import primitives
    from picking.cell import TCP_FRAME
    from picking.robot import IK_LIMIT_MARGIN, MAX_JOINT_STEP, READY_Q

    plant, inspector = validator.plant, validator.scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    rows = []
    for g in inspector.GetAllGeometryIds(Role.kProximity):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(g))
        X = plant.EvalBodyPoseInWorld(context, body) @ inspector.GetPoseInFrame(g)
        rows.append(f"{inspector.GetName(g)}|{inspector.GetShape(g)!r}|"
                    f"{np.round(X.GetAsMatrix34(), 6).tolist()}")
    control = validator.control_plant
    control_context = control.CreateDefaultContext()
    control.SetPositions(control_context, READY_Q)
    X_tcp = control.GetFrameByName(TCP_FRAME).CalcPoseInWorld(control_context)
    rows = sorted(rows) + [
        f"limits|{np.round(control.GetPositionLowerLimits(), 6).tolist()}|"
        f"{np.round(control.GetPositionUpperLimits(), 6).tolist()}",
        f"tcp|{np.round(X_tcp.GetAsMatrix34(), 6).tolist()}|ready|{READY_Q.tolist()}",
        f"check|{IK_LIMIT_MARGIN}|{MAX_JOINT_STEP}|{primitives.APPROACH}|"
        f"{primitives.APPROACH_DISTANCE}|{LIFT_HEIGHT}|bin|{validator.X_W_bin.translation().round(6).tolist()}",
        f"grid|{dataclasses.astuple(grid)}|format|{FORMAT}",
    ]
    return hashlib.sha256("\n".join(rows).encode()).hexdigest()[:16]


def cell_plan(primitive: Primitive, roll: float, pitch: float, yaw: float, p_target_world: np.ndarray,
              width: float) -> Plan:
    """The waypoints of a primitive at one cell's pose (a shift without its push: only its pre-pose and
    target are in the map)."""
    R = RotationMatrix(A.gripper_rotation(roll, pitch, yaw))
    return plan_at(primitive, R, np.asarray(p_target_world, float), width, {"distance": 0.0, "direction": 0.0})


CELL_WIDTH = {Primitive.GRASP: 0.05, Primitive.SHIFT: 0.0}  # finger opening of a cell's plan


def _cells(grid: ReachGrid, primitive: Primitive) -> list[tuple[int, ...]]:
    return list(np.ndindex(*grid.shape(primitive)))


def _answer(validator, grid: ReachGrid, primitive: Primitive, index: tuple[int, ...]) -> tuple[float, float, float]:
    """(joint path, clear, q7): the arm has a joint path through the cell's waypoints; on it, its links touch
    nothing (``validator`` sees only the arm's links, :func:`arm_links_validator`); and joint 7's angle at the
    target (NaN without a path), which poses the sixth link against the hand (:meth:`Validator.reachable`)."""
    ix, iy, iz, ir, ip, iw = index
    rolls, pitches = grid.angles(primitive)
    p = validator.X_W_bin @ np.array([grid.x[ix], grid.y[iy], 0.0])
    p[2] = grid.z[iz]
    width = CELL_WIDTH[Primitive(primitive)]
    plan = cell_plan(primitive, rolls[ir], pitches[ip], grid.yaw[iw], p, width)
    legs = ("end",) if Primitive(primitive) == Primitive.GRASP else ()
    path = validator.arm_path(plan, legs, descent_samples=grid.descent_samples, collisions=False)
    if not isinstance(path, list):
        return 0.0, 0.0, float("nan")
    openings = (width, width) + (0.0,) * len(legs)
    clear = not any(validator.arm_collides(q, w) for q, w in zip(path, openings))
    return 1.0, float(clear), float(path[1][6])


def arm_links_validator(validator_type: type, scenario):
    """A new ``validator_type`` (``picking.validation.Validator``) of ``scenario``'s cell whose collision
    queries see only the arm's links against the cell: hand, fingers and camera against the walls change
    within a centimetre, which the batch check's points resolve and a nearest-cell lookup would not."""
    from pydrake.all import CollisionFilterDeclaration, GeometrySet

    v = validator_type(scenario)
    plant, inspector = v.plant, v.scene_graph.model_inspector()
    hand = [g for m in (v.models.hand, v.models.camera) for b in plant.GetBodyIndices(m)
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
    everything = inspector.GetAllGeometryIds()
    v.scene_graph.collision_filter_manager(v.sg_context).Apply(
        CollisionFilterDeclaration().ExcludeBetween(GeometrySet(hand), GeometrySet(everything)))
    return v


_WORKER = {}


def _worker_init(validator_type, scenario, grid):
    _WORKER["validator"], _WORKER["grid"] = arm_links_validator(validator_type, scenario), grid


def _worker_chunk(args):
    primitive, indices = args
    return [_answer(_WORKER["validator"], _WORKER["grid"], primitive, i) for i in indices]


def build(validator, grid: ReachGrid | None = None, processes: int | None = None,
          progress: bool = True) -> ReachabilityMap:
    """Runs :meth:`Validator.arm_path` at every cell (a few minutes on two cores for the default grid)."""
    from tqdm import tqdm

    grid = grid or ReachGrid()
    processes = processes or os.cpu_count() or 1
    work = [(p, _cells(grid, p)) for p in (Primitive.GRASP, Primitive.SHIFT)]
    total = sum(len(c) for _, c in work)
    bar = tqdm(total=total, desc="reachability map", unit="cell", file=sys.stderr, disable=not progress)
    path, clear, q7 = {}, {}, {}
    chunk = 256
    if processes > 1:
        import multiprocessing

        pool = multiprocessing.get_context("spawn").Pool(processes, _worker_init,
                                                         (type(validator), validator.scenario, grid))
    else:
        pool, arm_links = None, arm_links_validator(type(validator), validator.scenario)
    try:
        for p, cells in work:
            chunks = [(p, cells[i:i + chunk]) for i in range(0, len(cells), chunk)]
            results = []
            answers = pool.imap(_worker_chunk, chunks) if pool else \
                ([_answer(arm_links, grid, p, i) for i in c] for _, c in chunks)
            for part in answers:
                results += part
                bar.update(len(part))
            answers_ = np.array(results, np.float64).reshape(*grid.shape(p), 3)
            path[p], clear[p] = answers_[..., 0] > 0.5, answers_[..., 1] > 0.5
            q7[p] = answers_[..., 2].astype(np.float32)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
        bar.close()
    return ReachabilityMap(grid, path, clear, cell_key(validator, grid), q7)


def save(m: ReachabilityMap, path: Path) -> None:
    atomic.savez(path, key=np.array(m.key), **{f"{name}_{kind}": getattr(m, kind)[p] for p, name in
                                               ((Primitive.GRASP, "grasp"), (Primitive.SHIFT, "shift"))
                                               for kind in ("path", "clear", "q7")})


def load(path: Path, grid: ReachGrid, key: str) -> ReachabilityMap | None:
    """The map in ``path`` if it is the one for ``key`` and has the grid's shape, else None."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"]) != key:
                return None
            arrays = {kind: {p: data[f"{name}_{kind}"].astype(np.float32 if kind == "q7" else bool) for p, name in
                             ((Primitive.GRASP, "grasp"), (Primitive.SHIFT, "shift"))}
                      for kind in ("path", "clear", "q7")}
    except (OSError, KeyError, ValueError):
        return None
    if any(a.shape != grid.shape(p) for kind in arrays.values() for p, a in kind.items()):
        return None
    return ReachabilityMap(grid, arrays["path"], arrays["clear"], key, arrays["q7"])


def for_validator(validator, grid: ReachGrid | None = None, progress: bool = True) -> ReachabilityMap | None:
    """The map of this validator's cell: shipped, cached, or built now (and cached). None when switched
    off with ``PICKING_REACHABILITY=off``."""
    setting = os.environ.get("PICKING_REACHABILITY", "on").lower()
    if setting not in ("on", "off"):
        raise ValueError(f"PICKING_REACHABILITY must be 'on' or 'off', got {setting!r}")
    if setting == "off":
        return None
    grid = grid or ReachGrid()
    key = cell_key(validator, grid)
    for folder in (SHIPPED_DIR, cache_dir()):
        found = load(folder / f"{key}.npz", grid, key)
        if found is not None:
            return found
    print(f"reachability map: no map for this cell (key {key}); building it once (about 12 min on one core; "
          f"`picking-cli reachability --scene ...` uses every core), cached in {cache_dir()}", file=sys.stderr)
    # In this process: worker processes would re-import the caller's main module, which not every caller
    # guards (``picking-cli reachability`` uses both cores).
    m = build(validator, grid, processes=1, progress=progress)
    cache_dir().mkdir(parents=True, exist_ok=True)
    save(m, cache_dir() / f"{key}.npz")
    return m
