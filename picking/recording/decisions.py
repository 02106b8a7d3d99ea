"""What a decision saw: the candidates the validator rejected, stand-in maps for policies without
Q-maps, and the outcome line of the action log."""

from __future__ import annotations

import numpy as np

from picking import action_space as A
from picking.action_space import Primitive

from .geometry import REJECTED_BATCH_MAX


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
