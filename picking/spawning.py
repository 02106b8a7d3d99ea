"""Where an episode's objects start: which bodies of the station's pool are used, and their drop poses in the
source bin frame (origin at the inner floor centre), for the scene's placement (random, close_to_wall, mixed,
listed). Deterministic for a generator's state."""

from __future__ import annotations

import numpy as np
from pydrake.all import Quaternion, RigidTransform, RollPitchYaw, RotationMatrix

from picking.cell import SOURCE_BIN_INNER
from picking.scenario import Objects


def choose_objects(spec: Objects, pool: list, rng: np.random.Generator) -> list:
    """The pool's objects this episode uses: all of a listed scene, else count[0]..count[1] drawn by family."""
    if spec.placement == "listed":
        return list(pool)
    n = int(rng.integers(spec.count[0], spec.count[1] + 1))
    free = {name: [o for o in pool if o.family.name == name] for name in spec.families}
    chosen = []
    for _ in range(n):
        names = [k for k, v in free.items() if v]
        name = names[int(rng.integers(len(names)))]
        family = free[name]
        chosen.append(family.pop(int(rng.integers(len(family)))))
    return chosen


def spawn_poses(spec: Objects, objs: list, rng: np.random.Generator,
                placement: str | None = None) -> list[RigidTransform]:
    """Drop poses of ``objs`` in the source bin frame (``placement`` overrides the scene's, e.g. respawns)."""
    placement = placement or spec.placement
    if placement == "mixed":  # one draw per episode: all its objects go the same way
        placement = "close_to_wall" if rng.uniform() < spec.close_to_wall_share else "random"
    if placement == "listed":
        # Listed objects are built in list order, so a pool index is the list index.
        return [RigidTransform(RollPitchYaw(np.radians(spec.listed[o.index].rpy_deg)),
                               spec.listed[o.index].position) for o in objs]
    hx, hy = SOURCE_BIN_INNER[0] / 2, SOURCE_BIN_INNER[1] / 2
    z = spec.drop_height[0]
    poses = []
    for obj in objs:
        r = obj.family.half_extent(obj.size)
        margin = min(r, 0.6 * hx)
        if placement == "close_to_wall":
            band = max(spec.wall_band, margin + 0.005)
            wall = int(rng.integers(4))
            along = rng.uniform(-1.0, 1.0)
            depth = rng.uniform(margin * 0.6, band)
            x, y = [(hx - depth, along * (hy - margin)), (-hx + depth, along * (hy - margin)),
                    (along * (hx - margin), hy - depth), (along * (hx - margin), -hy + depth)][wall]
            # A flat, wall-parallel pose puts the object against the wall, as the setting intends.
            yaw = (0.0 if wall >= 2 else np.pi / 2) + rng.normal(0.0, 0.15)
            R = RotationMatrix.MakeZRotation(yaw)
        else:
            x, y = rng.uniform(-hx + margin, hx - margin), rng.uniform(-hy + margin, hy - margin)
            q = rng.normal(size=4)
            R = RotationMatrix(Quaternion(q / np.linalg.norm(q)))
        # Stack drop heights so no two objects start interpenetrating.
        z_lo = max(z, spec.drop_height[0]) + r
        height = min(z_lo + rng.uniform(0.0, max(spec.drop_height[1] - spec.drop_height[0], 0.0) / 4), 0.6)
        poses.append(RigidTransform(R, [x, y, height]))
        z = height + r + 0.005
    return poses
