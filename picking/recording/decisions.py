"""What a decision saw: the candidates the validator rejected, stand-in maps for policies without
Q-maps, the outcome line of the action log, and the decision's views in the recording (the chosen action
and its plan, the Q-maps with their colour scale, the rejected candidates), each logged through the
recorder's ``log`` (entity, *archetypes)."""

from __future__ import annotations

from collections.abc import Iterable

import cv2
import numpy as np
import rerun as rr

from picking import action_space as A
from picking.action_space import Primitive

from .geometry import (
    AXES_LENGTH,
    REJECTED_BATCH_MAX,
    _as_numpy,
    _pixel_centre,
    _transform,
    colorize,
    colour_scale,
    value_range,
    world_to_pixel,
)


# --------------------------------------------------------------------------- rejected candidates
class CandidateLog:
    """Context manager that watches a :class:`~picking.validation.Validator` while a policy decides and
    keeps what it rejected: exact checks with their reason, and small batch checks (the heuristic's
    candidate lists; whole-map checks of learned policies are only counted)."""

    def __init__(self, validator):
        self.validator = validator
        self.rejected: list[dict] = []  # {primitive, row, col, params, reason, stage}
        self.batch_checked = 0
        self.batch_rejected = 0
        self.exact_checked = 0

    def __enter__(self) -> CandidateLog:
        self.validator.listeners.append(self._heard)
        return self

    def __exit__(self, *exc) -> None:
        self.validator.listeners.remove(self._heard)

    def _heard(self, event: str, **what) -> None:
        """A :class:`~picking.validation.Validator` listener: ``exact`` (action, result) or ``batch``
        (primitive, params, pixels, feasible)."""
        if event == "exact":
            action, result = what["action"], what["result"]
            self.exact_checked += 1
            if not result.feasible:
                self.rejected.append({"primitive": Primitive(action.primitive), "row": int(action.row),
                                      "col": int(action.col), "params": np.asarray(action.params, float),
                                      "reason": result.reason, "stage": "exact"})
            return
        ok, pixels = what["feasible"], what["pixels"]
        self.batch_checked += len(ok)
        self.batch_rejected += int((~ok).sum())
        if what["whole_map"] or len(ok) > REJECTED_BATCH_MAX:
            return
        params = np.asarray(what["params"], float).reshape(len(ok), -1)
        for k in np.flatnonzero(~ok):
            self.rejected.append({
                "primitive": Primitive(what["primitive"]), "row": int(pixels[k][0]), "col": int(pixels[k][1]),
                "params": params[k], "stage": "batch",
                "reason": "batch check: the gripper would hit the bin or an object (pre-pose or target)"})


def feasibility_maps(env, observation, action) -> dict[Primitive, np.ndarray]:
    """Stand-in maps for policies without Q-maps: batch feasibility (1/0) at every pixel of the chosen
    action's parameters (chosen primitive) and of the mid-range parameters (the other one)."""
    maps = {}
    for prim in (Primitive.GRASP, Primitive.SHIFT):
        params = (np.asarray(action.params, float) if prim == action.primitive
                  else np.zeros(A.ACTION_DIMS[prim]))
        grid = np.repeat(params[None], A.HEIGHTMAP_SHAPE[0] * A.HEIGHTMAP_SHAPE[1], axis=0)
        maps[prim] = env.validator.batch_feasible(prim, grid, observation.heightmap).reshape(
            A.HEIGHTMAP_SHAPE).astype(np.float64)
    return maps


def describe_outcome(action, info: dict) -> str:
    if not info.get("feasible") or info.get("executed") is False:  # rejected; or validated, not run (real cell)
        return f"not executed ({info.get('reason')})"
    left = info.get("objects_left")
    if Primitive(action.primitive) == Primitive.GRASP:
        if info.get("success"):
            return f"grasped {info.get('held') or 'an object'}, placed in the second bin; {left} left"
        width = info.get("width")
        return f"grasp failed (nothing held, width {100 * width:.1f} cm); {left} left" if width is not None \
            else f"grasp failed; {left} left"
    return f"shift {'moved objects' if info.get('effective') else 'moved nothing'}; {left} left"


# --------------------------------------------------------------------------- views in the recording
def log_choice(log, X_W_bin, obs, action) -> str:
    """The chosen pixel and the plan it implies, on the heightmap and in the cell; returns its label."""
    from picking.primitives import plan as make_plan

    hm = obs.heightmap
    prim = Primitive(action.primitive)
    chosen_px = [_pixel_centre(action.row, action.col)]
    plan = make_plan(action, hm, X_W_bin)
    q_text = f"{action.q_value:.3f}" if action.q_value is not None else "n/a"
    label = f"{prim.name.lower()} Q={q_text}"
    log("heightmap/rgb/chosen", rr.Points2D(chosen_px, radii=1.2, colors=[(255, 0, 255)], labels=[label],
                                            show_labels=False))
    waypoints = [X.translation() for X in plan.waypoints()]
    log("heightmap/rgb/plan", rr.LineStrips2D([[world_to_pixel(p, X_W_bin) for p in waypoints]],
                                              colors=[(255, 0, 255)], radii=0.3))
    log("world/decision/target", _transform(plan.target), rr.Arrows3D(
        origins=np.zeros((3, 3)), vectors=AXES_LENGTH * np.eye(3),
        colors=[(255, 0, 0), (0, 255, 0), (0, 0, 255)], labels=["x", "y (fingers close)", "z (approach)"],
        show_labels=False))
    finger = plan.width / 2 + 0.006
    log("world/decision/target/fingers", rr.Boxes3D(
        centers=[[0, finger, -0.02], [0, -finger, -0.02]], half_sizes=[[0.01, 0.006, 0.025]] * 2,
        colors=[(255, 0, 255, 120)] * 2, fill_mode="solid"))
    log("world/decision/plan", rr.LineStrips3D([waypoints], colors=[(255, 0, 255)], radii=0.002),
        rr.Points3D(waypoints, radii=0.005, colors=[(255, 0, 255)],
                    labels=["pre", "target", "end", "retreat"], show_labels=False))
    return label


def log_q_maps(log, action, q_maps: dict | None, q_kind: str, label: str) -> None:
    """Q-maps (one colour scale over both primitives), the chosen pixel and each map's best."""
    prim = Primitive(action.primitive)
    chosen_px = [_pixel_centre(action.row, action.col)]
    if q_maps:
        arrays = {Primitive(p): _as_numpy(v).reshape(A.HEIGHTMAP_SHAPE) for p, v in q_maps.items()}
        lo, hi = value_range(np.concatenate([a.ravel() for a in arrays.values()])) if q_kind == "Q" else (0.0, 1.0)
        for p in (Primitive.GRASP, Primitive.SHIFT):
            entity = f"q/{p.name.lower()}"
            if p not in arrays:
                log(entity, rr.Clear(recursive=True))
                continue
            a = arrays[p]
            log(entity, rr.Image(colorize(a, lo, hi)))
            log_scale(log, f"{entity}/scale", lo, hi, a.shape[1], a.shape[0], cv2.COLORMAP_VIRIDIS)
            if p == prim:
                log(f"{entity}/chosen", rr.Points2D(chosen_px, radii=1.2, colors=[(255, 0, 255)],
                                                    labels=[label], show_labels=False))
            else:
                log(f"{entity}/chosen", rr.Clear(recursive=False))
            if q_kind == "Q" and np.isfinite(a).any():
                r, c = np.unravel_index(int(np.nanargmax(np.where(np.isfinite(a), a, -np.inf))), a.shape)
                log(f"{entity}/best", rr.Points2D([_pixel_centre(r, c)], radii=0.8,
                                                  colors=[(255, 255, 255)],
                                                  labels=[f"max {a[r, c]:.3f}"], show_labels=False))
            else:
                log(f"{entity}/best", rr.Clear(recursive=False))
    else:
        for p in ("grasp", "shift"):
            log(f"q/{p}", rr.Clear(recursive=True))


def log_scale(log, entity: str, lo: float, hi: float, width: float, height: float, colormap: int,
              unit: str = "", inside: bool = False) -> None:
    """The colour scale of the image at ``entity``'s parent, drawn under it (see colour_scale)."""
    bar, labels = colour_scale(lo, hi, width, height, colormap, unit, inside=inside)
    log(entity, bar)
    log(f"{entity}/labels", labels)


def log_rejected(log, X_W_bin, index: int, obs, rejected: Iterable[dict]) -> None:
    """The candidates the policy's checks rejected on the way to its choice, and why."""
    from picking.primitives import Action

    hm = obs.heightmap
    rejected = list(rejected)
    pts3, pts2, labels = [], [], []
    for r in rejected:
        x, y = A.pixel_to_xy(r["row"], r["col"])
        p_W = X_W_bin @ np.array([x, y, 0.0])
        p_W[2] = float(hm[3, r["row"], r["col"]])
        pts3.append(p_W)
        pts2.append(_pixel_centre(r["row"], r["col"]))
        labels.append(r["reason"])
    log("world/decision/rejected", rr.Points3D(np.reshape(pts3, (-1, 3)), radii=0.004,
                                               colors=[(230, 40, 40)], labels=labels, show_labels=False))
    log("heightmap/rgb/rejected", rr.Points2D(np.reshape(pts2, (-1, 2)), radii=0.6,
                                              colors=[(230, 40, 40)], labels=labels, show_labels=False))
    reasons: dict[str, int] = {}
    for r in rejected:
        reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    for r in [r for r in rejected if r["stage"] == "exact"][:20]:
        desc = Action(r["primitive"], r["row"], r["col"], r["params"]).describe()
        log("log/actions", rr.TextLog(f"#{index} rejected candidate {desc}: {r['reason']}",
                                      level=rr.TextLogLevel.DEBUG))
    if reasons:
        summary = "; ".join(f"{n}x {reason}" for reason, n in reasons.items())
        log("log/actions", rr.TextLog(f"#{index} {len(rejected)} candidates rejected before the choice: "
                                      f"{summary}", level=rr.TextLogLevel.DEBUG))
