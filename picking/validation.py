"""Feasibility of a primitive before anything moves, by Drake collision queries on the cell's geometry.

Exact check (:meth:`Validator.check`), for the action about to run: IK of every waypoint within the joint
limits (both yaw branches of the symmetric hand, since the wrist camera is not symmetric), then a
SceneGraph collision query of arm links, hand, fingers and camera against bins and table, and a check of
hand and camera against the heightmap (the objects, as the camera sees them) and fingers against the
walls on the way down.

Batch check (:meth:`Validator.batch_feasible`), for masking a whole Q-map: points sampled on the real
collision shapes of hand, fingers and camera, moved to every candidate pose at once in numpy, tested
against the bin's walls and floor and the heightmap. It is the paper's "sites of interest inside the
bin's bounding box" test with the shapes taken from the model instead of hand-placed points.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.all import (
    AddMultibodyPlantSceneGraph,
    CollisionFilterDeclaration,
    DiagramBuilder,
    GeometrySet,
)

from picking import action_space as A
from picking.action_space import Primitive
from picking.cell import BIN_WALL_HEIGHT, FINGER_JOINTS, TCP_FRAME, add_cell
from picking.primitives import Action, Plan, approach_offsets, interpolate, plan, push_offsets
from picking.robot import IK_LIMIT_MARGIN, MAX_JOINT_STEP, READY_Q, ArmIK, make_control_plant
from picking.scenario import Scenario
from picking.validation_geometry import (
    HALF_TURN,
    HALF_TURN_FLIP,
    CandidatePoses,
    half_turn_symmetric,
    padded_height,
    rotations,
    shape_points,
    sixth_link_points,
    transform,
    window_max,
)

WALL_MARGIN = 0.005  # m of clearance the batch check keeps from walls
HEIGHTMAP_MARGIN = 0.003  # m a point may sit below the heightmap surface before it counts as a hit
DESCENT_SAMPLES = 4  # interpolated poses checked between pre-pose and target
COARSE_STEP, COARSE_MIN_CANDIDATES = 6, 64  # the batch check tests every 6th point first from 64 candidates on
# m of clearance the reachability test keeps between the sixth link's points (1 cm apart) and the walls, per
# primitive. Joint 7 is interpolated between the map's cells (ReachabilityMap._q7), a degree or two off. On held-out
# candidates (benchmarks/reachability_rates.py), grasp false rejects / false accepts: 0 mm 2.2 % / 8.2 %, 1 mm 3.5 % /
# 5.7 %, 2 mm 4.0 % / 4.1 %, 3 mm 5.8 % / 3.6 %; shifts: 0 mm 5.8 % / 14.2 %, 1 mm 7.3 % / 13.8 %, 2 mm 9.5 % /
# 13.8 % (their misses are mostly at the push's end, where the margin does not act). With joint 7 from the nearest
# cell (before), 0 mm gave 4.0 % / 7.7 % for grasps. Points 3 cm apart (before that) missed the link's edge
# dipping a few mm over a wall's top.
SIXTH_LINK_MARGIN = {Primitive.GRASP: 0.001, Primitive.SHIFT: 0.0}
# m kept from the walls by hand, camera and closed fingers at a shift's push end, in the map's lookup. On 405
# held-out batch-feasible shifts (benchmarks/reachability_rates.py) it took the map's false accepts from 63 %
# to 16 % with its false rejects unchanged (5.1 %); 5 mm (the batch check's WALL_MARGIN) made them 12 %.
# Looking the push end up in the map itself, or its sixth link, added false rejects (to 9-13 %).
PUSH_END_MARGIN = 0.0


@dataclasses.dataclass
class Validation:
    feasible: bool
    reason: str  # "ok" or why not
    plan: Plan | None = None
    joint_path: list[np.ndarray] | None = None  # IK solution per waypoint
    ms: float = 0.0
    # What it answers for: the action's values and the heightmap (by identity) it was checked against.
    checked: tuple | None = dataclasses.field(default=None, repr=False, compare=False)

    def answers(self, action: Action, heightmap: np.ndarray) -> bool:
        """Whether this is the check of ``action`` as it is now, against this very heightmap."""
        return self.checked is not None and self.checked[1] is heightmap and self.checked[0] == _key(action)


def _key(action: Action) -> tuple:
    return int(action.primitive), action.row, action.col, np.asarray(action.params).tobytes()


class Validator:
    """Collision-query model of the cell (no objects, no renderer) plus the IK model of the arm."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario  # kept for the reachability map's build workers
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        self.models = add_cell(plant, scenario)
        plant.Finalize()
        self.X_W_bin = plant.GetFrameByName("bin", self.models.source_bin).CalcPoseInWorld(plant.CreateDefaultContext())
        self.plant, self.scene_graph = plant, scene_graph
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.sg_context = scene_graph.GetMyMutableContextFromRoot(self.context)
        self.control_plant = make_control_plant(scenario)
        self._arm_ik = ArmIK(self.control_plant, TCP_FRAME, IK_LIMIT_MARGIN)

        # Only robot-vs-cell contacts matter: filter the robot against itself.
        inspector = scene_graph.model_inspector()
        robot_bodies = [plant.get_body(b) for m in (self.models.arm, self.models.hand, self.models.camera)
                        for b in plant.GetBodyIndices(m)]
        robot_geometries = GeometrySet([g for b in robot_bodies for g in plant.GetCollisionGeometriesForBody(b)])
        scene_graph.collision_filter_manager(self.sg_context).Apply(
            CollisionFilterDeclaration().ExcludeWithin(robot_geometries))

        # Points on hand/camera and on each finger, in the TCP frame with the fingers at zero opening.
        tcp = plant.GetFrameByName(TCP_FRAME, self.models.hand)
        default = plant.CreateDefaultContext()
        X_TW = tcp.CalcPoseInWorld(default).inverse()
        self._body_points = []
        self._finger_points = []
        self._finger_axes = []
        finger_bodies = {plant.GetJointByName(j, self.models.hand).child_body().index(): j for j in FINGER_JOINTS}
        for body in robot_bodies:
            if body.model_instance() == self.models.arm:
                continue
            X_TB = X_TW @ plant.EvalBodyPoseInWorld(default, body)
            pts = []
            for g in plant.GetCollisionGeometriesForBody(body):
                pts.append(shape_points(inspector.GetShape(g), inspector.GetPoseInFrame(g)))
            if not pts:
                continue
            pts = np.vstack(pts)
            pts_T = (X_TB.rotation().matrix() @ pts.T).T + X_TB.translation()
            if body.index() in finger_bodies:
                joint = plant.GetJointByName(finger_bodies[body.index()], self.models.hand)
                axis = X_TB.rotation().matrix() @ np.asarray(joint.translation_axis())
                self._finger_points.append(pts_T)
                self._finger_axes.append(axis)
            else:
                self._body_points.append(pts_T)
        self._body_points = np.vstack(self._body_points)
        # The batch check tests the points the half turn maps onto the set itself (the housing) once for both
        # yaw branches and the rest (the camera) on each; the fingers are each other's image (ours).
        shared = half_turn_symmetric(self._body_points)
        self._shared_points = self._body_points[shared].astype(np.float32)
        own = self._body_points[~shared].astype(np.float32)
        self._own_points = (own, own * HALF_TURN_FLIP)  # per yaw branch
        self._fingers_shared = all(half_turn_symmetric(self.finger_points(w)).all() for w in (0.0, 0.08))
        self._q_seed = READY_Q.copy()
        # Told of every check, e.g. by a recording that shows what a decision rejected:
        # listener("exact", action=, result=) and listener("batch", primitive=, params=, pixels=, feasible=,
        # whole_map=).
        self.listeners: list = []
        self._arm_joints = [plant.GetJointByName(f"panda_joint{i}", self.models.arm) for i in range(1, 8)]
        self._link6_q7, self._link6_points = sixth_link_points(plant, inspector, self.models.arm, self._arm_joints[6], tcp,
                                                                    READY_Q)
        self._push_points = self.gripper_points(0.0).astype(np.float32)  # at a shift's end: fingers closed

    # ----------------------------------------------------------------- point models
    def gripper_points(self, width: float, with_fingers: bool = True) -> np.ndarray:
        """Sample points of hand, camera and (optionally) fingers at an opening, in the TCP frame."""
        return np.vstack([self._body_points, self.finger_points(width)]) if with_fingers else self._body_points.copy()

    def finger_points(self, width: float) -> np.ndarray:
        """Sample points of the two fingers at an opening, in the TCP frame (the tail of gripper_points)."""
        return np.vstack([p + a * (width / 2) for p, a in zip(self._finger_points, self._finger_axes)])

    def _points_hit(self, points_W: np.ndarray, heightmap: np.ndarray | None, floor: bool = True) -> np.ndarray:
        """Per point: would it hit a wall, the floor (unless ``floor`` is False), the table, or what the
        heightmap shows? ``points_W`` is (..., 3) in world; returns (...) bool."""
        p = points_W - self.X_W_bin.translation()
        padded = None if heightmap is None else padded_height(heightmap)
        return self._hits(p[..., 0], p[..., 1], points_W[..., 2], padded, floor=floor)

    def _hits(self, x: np.ndarray, y: np.ndarray, z_world: np.ndarray, padded: np.ndarray | None,
              margin: float = WALL_MARGIN, floor: bool = True) -> np.ndarray:
        """Per point at ``x``, ``y`` (bin frame) and ``z_world``: inside a wall (``margin`` kept from its
        inner face and rim), below the table (and ``margin``, where it is negative) unless ``floor`` is
        False, or below what the heightmap (``padded``, :func:`_padded_height`) shows."""
        hx, hy = A.BIN_INNER_SIZE[0] / 2 - margin, A.BIN_INNER_SIZE[1] / 2 - margin
        z_bin = z_world - float(self.X_W_bin.translation()[2])  # a Python float keeps float32 points float32
        hit = ~((np.abs(x) < hx) & (np.abs(y) < hy)) & (z_bin < BIN_WALL_HEIGHT + margin)
        if floor:
            hit |= z_world < min(margin, 0.0)
        if padded is not None:
            rows, cols = A.HEIGHTMAP_SHAPE
            i = np.clip(np.floor((x + A.BIN_INNER_SIZE[0] / 2) / A.RESOLUTION), -1, rows).astype(np.int32)
            j = np.clip(np.floor((y + A.BIN_INNER_SIZE[1] / 2) / A.RESOLUTION), -1, cols).astype(np.int32)
            flat = (i + 1) * np.int32(cols + 2) + (j + 1)  # one gather from the padded map
            hit |= z_world < padded.ravel().take(flat) - HEIGHTMAP_MARGIN
        return hit

    def _any_hit(self, R: np.ndarray, offsets: np.ndarray, points: np.ndarray, padded: np.ndarray | None,
                 margin: float = WALL_MARGIN) -> np.ndarray:
        """(N,) bool: does any of ``points`` ((P, 3), or (N, P, 3) per candidate; TCP frame), turned by ``R``
        (N, 3, 3) and moved by ``offsets`` (N, 3, TCP in the bin frame), hit what :meth:`_hits` tests?
        float32 throughout and one coordinate at a time: the batch check's inner loop. Most of a search's
        candidates hit something, which every COARSE_STEP-th point tells as well: those first, the rest only
        for the candidates they leave clear (the same answer, 2-3x faster for shifts)."""
        if len(R) >= COARSE_MIN_CANDIDATES and points.ndim == 2 and len(points) >= 4 * COARSE_STEP:
            hit = self._any_hit(R, offsets, points[::COARSE_STEP], padded, margin)
            clear = np.flatnonzero(~hit)
            hit[clear] = self._any_hit(R[clear], offsets[clear], np.delete(points, np.s_[::COARSE_STEP], 0),
                                       padded, margin)
            return hit
        if len(R) == 0:
            return np.zeros(0, bool)
        turned = np.matmul(R, points.T if points.ndim == 2 else points.transpose(0, 2, 1))  # (N, 3, P)
        off = offsets.astype(np.float32)
        x, y, z = (turned[:, k, :] + off[:, k, None] for k in range(3))
        return self._hits(x, y, z + np.float32(self.X_W_bin.translation()[2]), padded, margin).any(1)

    # ----------------------------------------------------------------- batch form
    def candidate_poses(self, primitive: Primitive, params: np.ndarray, heightmap: np.ndarray,
                        pixels: np.ndarray | None = None) -> CandidatePoses:
        """The target poses of many candidates, as the plan will make them (z from the heightmap), for the
        batch check and the reachability map. Arguments as in :meth:`batch_feasible`."""
        prim = Primitive(primitive)
        if pixels is None:
            rr, cc = np.meshgrid(np.arange(A.HEIGHTMAP_SHAPE[0]), np.arange(A.HEIGHTMAP_SHAPE[1]), indexing="ij")
            pixels = np.stack([rr.ravel(), cc.ravel()], 1)
        pixels = np.asarray(pixels).reshape(-1, 2)
        params = np.asarray(params, dtype=np.float64).reshape(len(pixels), -1)
        values = A.denormalize(prim, params)
        names = [p.name for p in A.PARAMETERS[prim]]
        get = lambda n: values[:, names.index(n)] if n in names else np.zeros(len(values))
        roll, pitch, yaw = get("roll"), get("pitch"), get("yaw")
        R = rotations(roll, pitch, yaw)  # (N, 3, 3)
        x, y = A.pixel_to_xy(pixels[:, 0], pixels[:, 1])
        depth = A.GRASP_DEPTH if prim == Primitive.GRASP else A.SHIFT_DEPTH
        top = window_max(heightmap[3], A.HEIGHT_WINDOW)[pixels[:, 0], pixels[:, 1]]
        widths = get("width") if prim == Primitive.GRASP else np.zeros(len(values))
        z = np.maximum(top - depth, A.min_tcp_height(R, widths))
        p_target = np.stack([x, y, np.zeros_like(x)], 1) + self.X_W_bin.translation()
        p_target[:, 2] = z
        return CandidatePoses(pixels, params, values, roll, pitch, yaw, R, widths, p_target)

    def batch_feasible(self, primitive: Primitive, params: np.ndarray, heightmap: np.ndarray,
                       pixels: np.ndarray | None = None, half_turn: bool = False) -> np.ndarray:
        """Feasibility of many candidates at once. ``params`` is (N, dims) normalized, ``pixels`` (N, 2)
        rows/cols (default: every cell, with params (H*W, dims)). Checks the pre-pose (all parts) and the
        target (hand and camera; the fingers are meant to reach around or touch the object).
        ``half_turn`` (ours): a candidate also passes when the hand turned half a turn about the tool axis
        clears (the camera on the other side: the exact check's second yaw branch, ``Plan.half_turned``);
        False: the plan's branch alone. At a wall the exact check often passes on that branch only, which
        the batch check then dropped before the exact check saw it (docs/decisions.md)."""
        prim = Primitive(primitive)
        whole_map = pixels is None
        poses = self.candidate_poses(prim, params, heightmap, pixels)
        padded = None if heightmap is None else padded_height(heightmap)
        feasible = self._hand_clears(poses, padded, half_turn)
        for listener in self.listeners:
            listener("batch", primitive=prim, params=poses.params, pixels=poses.pixels, feasible=feasible,
                     whole_map=whole_map)
        return feasible

    def _hand_clears(self, poses: CandidatePoses, padded: np.ndarray | None, half_turn: bool) -> np.ndarray:
        """The batch check of ``poses``: the hand as the plan holds it or, ``half_turn``, also half a turn
        about the tool axis. The points the half turn maps onto the set itself are tested once for both
        branches: the same answers as testing each branch whole, up to float32 rounding of those points'
        images (none of 208,370 candidates of recorded decisions differed), at 20 % less time."""
        R, widths, p_target = poses.R, poses.widths, poses.p_target
        R32, target = R.astype(np.float32), p_target - self.X_W_bin.translation()
        branches = self._own_points[:2 if half_turn else 1]
        # The target (hand and camera, whatever the opening) first, all candidates at once; the pre-pose (all
        # parts) only where a branch's target is clear, grouped by rounded width to share the fingers' points.
        clear = np.flatnonzero(~self._any_hit(R32, target, self._shared_points, padded))
        target_clear = []
        for own in branches:
            target_clear.append(np.zeros(len(R), bool))
            target_clear[-1][clear] = ~self._any_hit(R32[clear], target[clear], own, padded)
        feasible, either = np.zeros(len(R), bool), np.logical_or.reduce(target_clear)
        rounded = np.round(widths, 2)
        for w in np.unique(rounded[either]):
            group = np.flatnonzero(either & (rounded == w))
            fingers = self.finger_points(float(w)).astype(np.float32)
            shared = np.vstack([self._shared_points, fingers]) if self._fingers_shared else self._shared_points
            pre = p_target[group] + approach_offsets(R[group]) - self.X_W_bin.translation()
            passed = ~self._any_hit(R32[group], pre, shared, padded)
            group, pre = group[passed], pre[passed]
            for turn, (branch_clear, own) in enumerate(zip(target_clear, branches)):
                if not self._fingers_shared:
                    own = np.vstack([own, fingers * HALF_TURN_FLIP if turn else fingers])
                todo = np.flatnonzero(branch_clear[group] & ~feasible[group])
                feasible[group[todo]] = ~self._any_hit(R32[group[todo]], pre[todo], own, padded)
        return feasible

    # ----------------------------------------------------------------- the arm, ahead of time
    @property
    def reachability(self):
        """The cell's :class:`picking.reachability.ReachabilityMap` (loaded or built on first use), or None
        when switched off."""
        if not hasattr(self, "_reachability"):
            from picking import reachability

            self._reachability = reachability.for_validator(self)
        return self._reachability

    def reachable(self, primitive: Primitive, params: np.ndarray, heightmap: np.ndarray,
                  pixels: np.ndarray | None = None) -> np.ndarray:
        """Per candidate (arguments as in :meth:`batch_feasible`): whether the reachability map expects the
        arm to get through the primitive's waypoints on either yaw branch, with the sixth link, posed by the
        map's joint-7 angle, clear of walls, floor and table; for a shift, with hand, camera and fingers
        clear of the walls at the push's end too, on the same branch; all True without a map. A policy skips
        the exact check of a candidate this rejects; the exact check stays the final word on what runs."""
        poses = self.candidate_poses(primitive, params, heightmap, pixels)
        if self.reachability is None:
            return np.ones(len(poses.pixels), bool)
        t_bin = self.X_W_bin.translation()
        p_bin = poses.p_target - t_bin
        p_bin[:, 2] = poses.p_target[:, 2]
        push_end = None
        if Primitive(primitive) == Primitive.SHIFT:
            names = [q.name for q in A.PARAMETERS[Primitive.SHIFT]]
            distance, direction = (poses.values[:, names.index(n)] for n in ("distance", "direction"))
            push_end = poses.p_target - t_bin + push_offsets(distance, direction)
        out = np.zeros(len(p_bin), bool)
        for (ok, q7), R in zip(self.reachability.branches(primitive, poses.roll, poses.pitch, poses.yaw, p_bin),
                               (poses.R, poses.R @ HALF_TURN)):
            # The sixth link at the joint-7 angle the map found, against walls, floor and table: it meets
            # the near wall within a centimetre, finer than the map's grid.
            ok = ok & np.isfinite(q7)
            ask = np.flatnonzero(ok)
            k = np.clip(np.searchsorted(self._link6_q7, q7[ask]), 0, len(self._link6_q7) - 1)
            hits = self._any_hit(R[ask].astype(np.float32), poses.p_target[ask] - t_bin,
                                 self._link6_points[k], None, margin=SIXTH_LINK_MARGIN[Primitive(primitive)])
            if push_end is not None:  # the push's end: the batch check tests the hand at the target only
                rest = ask[~hits]
                hits[~hits] = self._any_hit(R[rest].astype(np.float32), push_end[rest], self._push_points, None,
                                            margin=PUSH_END_MARGIN)
            ok[ask[hits]] = False
            out |= ok
        return out

    def reachable_actions(self, actions, heightmap: np.ndarray) -> np.ndarray:
        """:meth:`reachable` for a list of actions (any primitives), in their order."""
        out = np.ones(len(actions), bool)
        for primitive in {Primitive(a.primitive) for a in actions}:
            index = [k for k, a in enumerate(actions) if Primitive(a.primitive) == primitive]
            params = np.stack([np.asarray(actions[k].params, np.float64) for k in index])
            pixels = np.array([[actions[k].row, actions[k].col] for k in index])
            out[index] = self.reachable(primitive, params, heightmap, pixels)
        return out

    def first_feasible(self, actions, heightmap: np.ndarray) -> Action | None:
        """The first of ``actions`` (in their order) that passes the exact check, None if none does. Those the
        reachability map rejects are skipped without an exact check, so the answer is the one a loop of
        exact checks over all of them would give, unless the map wrongly rejects it."""
        if not actions:
            return None
        for action, reachable in zip(actions, self.reachable_actions(actions, heightmap)):
            if reachable and self.check(action, heightmap).feasible:
                return action
        return None

    # ----------------------------------------------------------------- exact form
    def arm_collides(self, q: np.ndarray, finger_opening: float = 0.0) -> bool:
        """Whether the arm, hand or camera at joint positions ``q`` would touch the cell (bins, table)."""
        return self._in_collision(np.asarray(q, float), finger_opening)

    def _in_collision(self, q: np.ndarray, finger_opening: float) -> bool:
        plant, ctx = self.plant, self.plant_context
        plant.SetPositions(ctx, self.models.arm, q)
        plant.SetPositions(ctx, self.models.hand, [finger_opening / 2] * 2)
        query = self.scene_graph.get_query_output_port().Eval(self.sg_context)
        return query.HasCollisions()

    def check(self, action: Action, heightmap: np.ndarray) -> Validation:
        """The full check of one action; the returned plan uses the yaw branch that passed."""
        start = time.perf_counter()
        if action.validation is not None and action.validation.answers(action, heightmap):
            self._tell(action, action.validation)  # a policy checked it; the env asks again
            return action.validation
        base = plan(action, heightmap, self.X_W_bin)
        reasons = []
        result = None
        for candidate in (base, base.half_turned()):
            outcome = self._check_plan(candidate, heightmap)
            if isinstance(outcome, list):
                result = Validation(True, "ok", candidate, outcome, 1e3 * (time.perf_counter() - start))
                break
            reasons.append(outcome)
        if result is None:
            reason = reasons[0] if reasons[0] == reasons[1] else f"{reasons[0]} (turned 180 deg: {reasons[1]})"
            result = Validation(False, reason, base, None, 1e3 * (time.perf_counter() - start))
        result.checked = (_key(action), heightmap)
        action.validation = result  # carried to the env, which then does not check it again
        self._tell(action, result)
        return result

    def _tell(self, action: Action, result: Validation) -> None:
        for listener in self.listeners:
            listener("exact", action=action, result=result)

    def _check_plan(self, p: Plan, heightmap: np.ndarray) -> list[np.ndarray] | str:
        # Objects (via the heightmap): everything at the pre-pose, hand and camera along the descent.
        body, fingers = self.gripper_points(p.width, with_fingers=False), self.finger_points(p.width)
        full = np.vstack([body, fingers])
        if self._points_hit(transform(p.pre, full), heightmap).any():
            return "pre-pose collides with the bin or the objects"
        for s in np.linspace(0, 1, DESCENT_SAMPLES + 1)[1:]:
            X = interpolate(p.pre, p.target, s)
            if self._points_hit(transform(X, body), heightmap).any():
                return "descent: hand or camera would hit the bin or an object"
            # The fingers are meant to reach around or press on the objects, and a fingertip meeting the floor
            # only stops the descent early (contact), but a finger must never come down into a wall (ours:
            # the check left the fingers out here, so such grasps failed only in execution).
            if self._points_hit(transform(X, fingers), None, floor=False).any():
                return "descent: a finger would hit a wall"
        return self.arm_path(p)

    def arm_path(self, p: Plan, legs: tuple[str, ...] = ("end", "retreat"),
                 descent_samples: int = DESCENT_SAMPLES, collisions: bool = True) -> list[np.ndarray] | str:
        """The arm's part of the exact check: joint positions at pre-pose, target and ``legs`` (within the
        limits, a continuous path between neighbours, with ``collisions`` no collision with the cell), or
        why not. The reachability map (:mod:`picking.reachability`) is built with this very function."""
        # IK for the target first (the hardest pose), then outwards from it along the path, each seeded by
        # its neighbour so the joint path is continuous for differential IK to follow. The answer is the
        # conjunction of every test, so they run cheapest and most often failing first (the target's
        # collisions, the lift or push, then the four IKs of the descent): a rejection costs a few IKs.
        openings = {"pre": p.width, "target": p.width, "end": 0.0, "retreat": 0.0}

        def collides(name: str) -> bool:
            return collisions and self._in_collision(path[name], openings[name])

        target = self._arm_ik.solve(p.target, self._q_seed, READY_Q)
        if target is None:
            return "target: out of reach (no IK within the joint limits)"
        path = {"target": target}
        if collides("target"):
            return "target: the robot would collide with the cell"
        q, X_previous = target, p.target
        for name in legs:
            X = getattr(p, name)
            if not X.IsExactlyEqualTo(X_previous):  # a grasp's retreat is its lift: the same joints
                q_next = self._arm_ik.solve(X, q)
                if q_next is None or np.abs(q_next - q).max() > MAX_JOINT_STEP:
                    return f"{name}: no continuous joint path within the limits"
                q = q_next
            path[name], X_previous = q, X
            if collides(name):
                return f"{name}: the robot would collide with the cell"
        q = target
        for s in np.linspace(1, 0, descent_samples + 1)[1:]:  # back up the descent to the pre-pose
            q_next = self._arm_ik.solve(interpolate(p.pre, p.target, s), q)
            if q_next is None or np.abs(q_next - q).max() > MAX_JOINT_STEP:
                return "descent: no continuous joint path within the limits"
            q = q_next
        path["pre"] = q
        if collides("pre"):
            return "pre: the robot would collide with the cell"
        return [path[name] for name in ("pre", "target", *legs)]

