"""The recorder of one bin session (the package docstring describes its entity tree and timelines)."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
import rerun as rr

from picking import action_space as A

from .blueprint import default_blueprint
from .decisions import describe_outcome, log_choice, log_q_maps, log_rejected, log_scale
from .geometry import (
    AXES_LENGTH,
    MASK_CLASSES,
    POINTS_MAX,
    _quat_xyzw,
    _rgba,
    _sanitize,
    _transform,
    shape_archetype,
    value_range,
)
from .tools import _grpc_url, rerun_executable

# The arm's signals recorded at every control tick, where the station has them: port -> entity (7 series each).
ARM_SIGNALS = {
    "arm.position_measured": "robot/joints/position_measured",
    "arm.position_commanded": "robot/joints/position_commanded",
    "arm.torque_commanded": "robot/joints/torque_commanded",
    "arm.torque_measured": "robot/joints/torque_measured",  # the real arm's sensors; not simulated
    "arm.external_force": "robot/hand/external_force",  # franky's estimate at the hand: force N, torque N m (6)
}


def _has_output(station, name: str) -> bool:
    try:
        station.output(name)
    except Exception:  # a port the station does not have (KeyError on hardware, RuntimeError in the diagram)
        return False
    return True


def _simulated(station) -> bool:
    """The cell's geometry and body poses are a simulator's to give (picking.station_interface)."""
    from picking.station_interface import SimulatedStation

    return isinstance(station, SimulatedStation) and hasattr(station, "plant")


# --------------------------------------------------------------------------- the recorder
class SessionRecorder:
    """Records bin sessions to an ``.rrd`` file and/or a viewer.

    Use: ``rec = SessionRecorder(path)``; build ``PickingEnv(..., observer=rec.on_tick)``; then
    ``rec.attach(env.station)``, ``rec.begin_session(env, info)``, per action ``rec.log_decision(...)``
    before ``env.step`` and ``rec.log_outcome(...)`` after it, and ``rec.close()`` (also a context manager).
    """

    def __init__(self, path: str | Path | None = None, *, spawn: bool = False, connect: str | None = None,
                 application_id: str = "picking", recording_name: str | None = None,
                 points_max: int = POINTS_MAX, spawn_port: int = 9876):
        if path is None and not spawn and connect is None:
            raise ValueError("SessionRecorder needs a file path, spawn=True or a connect address")
        self.path = Path(path) if path is not None else None
        self.points_max = points_max
        self.stream = rr.RecordingStream(application_id, recording_id=None)
        self.stream.set_log_time_enabled(False)  # sim_time and decision are the meaningful timelines
        if recording_name:
            self.stream.send_recording_name(recording_name)
        self._tmp: Path | None = None
        sinks = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.{id(self):x}.part")
            sinks.append(rr.FileSink(str(self._tmp)))
        if spawn:
            rr.spawn(port=spawn_port, connect=False, hide_welcome_screen=True, executable_path=rerun_executable(),
                     recording=self.stream)
            connect = connect or f"rerun+http://127.0.0.1:{spawn_port}/proxy"
        if connect is not None:
            sinks.append(rr.GrpcSink(_grpc_url(connect)))
        self.stream.set_sinks(*sinks, default_blueprint=default_blueprint())
        self.station = None
        self._bodies: dict[int, str] = {}  # moving body index -> entity path
        self._object_paths: dict[int, str] = {}
        self._object_geometry: dict[int, list] = {}
        self._shown_objects: set[int] = set()
        self._motion: dict[str, list] = {}
        self._width: list[tuple[float, float]] = []
        self._signals: dict[str, list] | None = None  # ARM_SIGNALS port -> ticks, once the station is known
        self._commanded: list[tuple] = []  # ticks of the commanded TCP pose
        self._rng = np.random.default_rng(0)
        self._objects_at_start = 0
        self._successes = 0
        self._closed = False
        self._last_time = float("-inf")  # the sim_time of the last logged row (_time)
        self._last_decision = -1
        self._q_range: tuple[float, float] | None = None  # the Q plot's y range, widened to fit every value

    # ------------------------------------------------------------------ time
    def _time(self, decision: int | None = None) -> None:
        """Sets the timelines for what is logged next: the station's clock, a microsecond past the last row
        when the clock has not moved (a rejected action moves nothing), so log rows keep their order."""
        self.stream.reset_time()
        t = max(float(self.station.time()), self._last_time + 1e-6)
        self._last_time = t
        self.stream.set_time("sim_time", duration=t)
        if decision is not None:
            self.stream.set_time("decision", sequence=int(decision))

    def log(self, entity: str, *archetypes, static: bool = False) -> None:
        self.stream.log(entity, *archetypes, static=static)

    # ------------------------------------------------------------------ the cell
    def attach(self, station) -> None:
        """Logs the cell's geometry once (static): one entity per body, one child per shape."""
        if self.station is station:
            return
        from pydrake.all import BodyIndex, Role

        self.station = station
        # Now that the cell is known, the 3D view opens looking into the source bin.
        self.stream.send_blueprint(default_blueprint(station.X_W_source_bin.translation()))
        # The commanded TCP (its pose at every tick): axes beside the measured arm, to see how it tracks.
        self.log("world/robot/tcp_commanded", rr.Arrows3D(
            origins=np.zeros((3, 3)), vectors=0.5 * AXES_LENGTH * np.eye(3),
            colors=[(255, 120, 120), (120, 255, 120), (120, 120, 255)]), static=True)
        if not _simulated(station):  # a real cell: only what its ports measure (the TCP, the hand) is logged
            self.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            return
        plant, inspector = station.plant, station.scene_graph.model_inspector()
        models = station.models
        robot_models = {models.arm, models.hand, models.camera}
        object_bodies = {int(station.object_body(o).index()): o for o in station.objects}
        welded = {int(b.index()) for b in plant.GetBodiesWeldedTo(plant.world_body())}
        names = [plant.get_body(BodyIndex(i)).name() for i in range(plant.num_bodies())]
        ctx = station.plant_context
        self.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for i in range(plant.num_bodies()):
            body = plant.get_body(BodyIndex(i))
            frame_id = plant.GetBodyFrameIdIfExists(body.index())
            if frame_id is None or body.index() == plant.world_body().index():
                continue
            geometries = inspector.GetGeometries(frame_id, Role.kIllustration) or \
                inspector.GetGeometries(frame_id, Role.kPerception)
            if not geometries:
                continue
            model_name = plant.GetModelInstanceName(body.model_instance())
            if i in object_bodies:
                path = f"world/objects/{model_name}"
            else:
                name = body.name() if names.count(body.name()) == 1 else model_name
                group = "robot" if body.model_instance() in robot_models else "cell"
                path = f"world/{group}/{_sanitize(name)}"
            if i in object_bodies:
                self._object_paths[i] = path
                self._object_geometry[i] = geometries
                continue
            self._log_shapes(path, geometries)
            if i in welded:
                self.log(path, _transform(plant.EvalBodyPoseInWorld(ctx, body)), static=True)
            else:
                self._bodies[i] = path

    def _log_shapes(self, path: str, geometries) -> None:
        inspector = self.station.scene_graph.model_inspector()
        used: set[str] = set()
        for g in geometries:
            props = inspector.GetIllustrationProperties(g) or inspector.GetPerceptionProperties(g)
            archetype = shape_archetype(inspector.GetShape(g), _rgba(props))
            if archetype is None:
                continue
            child = _sanitize(inspector.GetName(g))
            while child in used:
                child += "_"
            used.add(child)
            self.log(f"{path}/{child}", _transform(inspector.GetPoseInFrame(g)), archetype, static=True)

    def begin_session(self, env, info: dict | None = None, policy: str = "", scene: str = "") -> None:
        """After ``env.reset``: shows this session's objects (hides the parked ones) and a snapshot."""
        self.attach(env.station)
        st = self.station
        active = {int(st.object_body(o).index()) for o in st.active_objects()} if _simulated(st) else set()
        self._objects_at_start = int((info or {}).get("objects", len(active)))
        self._successes = 0
        self._time()
        for i, path in self._object_paths.items():
            if i in active and i not in self._shown_objects:
                self._log_shapes(path, self._object_geometry[i])  # objects appear once they are used
                self._shown_objects.add(i)
            elif i not in active and i in self._shown_objects:
                self.log(path, rr.Transform3D(scale=0.0))  # parked far away: keep it out of the view
        self.snapshot()
        seed = (info or {}).get("seed", "")
        self.log("log/actions", rr.TextLog(
            f"session: scene {scene or st.scenario.source} seed {seed} policy {policy or '?'}; "
            f"{self._objects_at_start} objects in the source bin", level=rr.TextLogLevel.INFO))
        self.log("metrics/successes", rr.Scalars(0.0))
        self.log("metrics/clearance", rr.Scalars(0.0))
        self.log("metrics/objects_left", rr.Scalars(float(self._objects_at_start)))

    def _moving_paths(self) -> dict[int, str]:
        st = self.station
        paths = dict(self._bodies)
        for o in (st.active_objects() if _simulated(st) else ()):
            i = int(st.object_body(o).index())
            if i in self._object_paths:
                paths[i] = self._object_paths[i]
        return paths

    def snapshot(self, decision: int | None = None) -> None:
        """Every moving body's pose now, logged immediately (captures teleports and settling)."""
        self.flush_motion()
        st = self.station
        self._time(decision)
        for path, X in self._poses(st).items():
            self.log(path, _transform(X, 1.0))
        self.log("metrics/hand_width", rr.Scalars(float(st.output("hand.width_measured")[0])))

    def on_tick(self, station) -> None:
        """The env's observer: buffers every moving body's pose and the hand width at this tick."""
        if self.station is None:
            self.attach(station)
        t = float(station.time())
        for path, X in self._poses(station).items():
            self._motion.setdefault(path, []).append((t, *X.translation(), *_quat_xyzw(X.rotation())))
        self._width.append((t, float(station.output("hand.width_measured")[0])))
        if self._signals is None:
            self._signals = {name: [] for name in ARM_SIGNALS if _has_output(station, name)}
        for name, rows in self._signals.items():
            rows.append((t, *np.asarray(station.output(name), dtype=float)))
        X_cmd = station.tcp_commanded()
        if X_cmd is not None:
            self._commanded.append((t, *X_cmd.translation(), *_quat_xyzw(X_cmd.rotation())))

    __call__ = on_tick

    def _poses(self, station) -> dict:
        """Entity path -> pose of what moves: every body in simulation; the measured TCP on a real cell."""
        if not _simulated(station):
            return {"world/robot/tcp": station.tcp_pose()}
        poses = station.plant.get_body_poses_output_port().Eval(station.plant_context)
        return {path: poses[i] for i, path in self._moving_paths().items()}

    def flush_motion(self) -> None:
        """Sends the buffered ticks as columns (one chunk per body)."""
        for path, rows in self._motion.items():
            if not rows:
                continue
            a = np.asarray(rows, dtype=np.float64)
            self.stream.send_columns(path, indexes=[rr.TimeColumn("sim_time", duration=a[:, 0])],
                                     columns=rr.Transform3D.columns(translation=a[:, 1:4], quaternion=a[:, 4:8],
                                                                    scale=np.ones((len(a), 3))))
        self._motion = {}
        if self._width:
            a = np.asarray(self._width, dtype=np.float64)
            self.stream.send_columns("metrics/hand_width", indexes=[rr.TimeColumn("sim_time", duration=a[:, 0])],
                                     columns=rr.Scalars.columns(scalars=a[:, 1]))
            self._width = []
        for name, rows in (self._signals or {}).items():
            if rows:
                a = np.asarray(rows, dtype=np.float64)
                self.stream.send_columns(ARM_SIGNALS[name], indexes=[rr.TimeColumn("sim_time", duration=a[:, 0])],
                                         columns=rr.Scalars.columns(scalars=a[:, 1:]))
                rows.clear()
        if self._commanded:
            a = np.asarray(self._commanded, dtype=np.float64)
            self.stream.send_columns("world/robot/tcp_commanded", indexes=[rr.TimeColumn("sim_time", duration=a[:, 0])],
                                     columns=rr.Transform3D.columns(translation=a[:, 1:4], quaternion=a[:, 4:8]))
            self._commanded = []

    # ------------------------------------------------------------------ decisions
    def log_decision(self, index: int, observation, action, q_maps: dict | None = None,
                     rejected: Iterable[dict] = (), q_kind: str = "Q", note: str = "") -> None:
        """What the policy saw and chose, before the action runs. ``q_maps`` {Primitive: (60, 80)};
        ``q_kind`` "Q" or "feasibility" (stand-in maps, see :func:`feasibility_maps`)."""
        self.snapshot(index)
        self._time(index)
        self._last_decision = max(self._last_decision, int(index))
        self._log_camera(observation)
        self._log_heightmap(observation)
        X_W_bin = self.station.X_W_source_bin
        label = log_choice(self.log, X_W_bin, observation, action)
        log_q_maps(self.log, action, q_maps, q_kind, label)
        log_rejected(self.log, X_W_bin, index, observation, rejected)
        q_text = f"{action.q_value:.3f}" if action.q_value is not None else "n/a"
        maps = {"Q": "Q-maps", "feasibility": "q/* show batch feasibility (no Q-maps)"}.get(q_kind, q_kind)
        self.log("log/actions", rr.TextLog(
            f"#{index} decision: {action.describe()} Q={q_text} source={action.source} ({maps})"
            + (f"; {note}" if note else ""), level=rr.TextLogLevel.INFO))
        self.log("metrics/q_chosen", rr.Scalars(float(action.q_value) if action.q_value is not None else np.nan))
        self._fit_q_plot(action.q_value)

    def _log_camera(self, obs) -> None:
        """The wrist camera (pose, pinhole, colour and depth images) and its point cloud."""
        st = self.station
        h, w = obs.depth.shape
        k = st.intrinsics()  # the camera's pinhole (both stations, picking.perception.Intrinsics)
        self.log("world/camera", _transform(obs.X_WC), rr.Pinhole(
            image_from_camera=[[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1]],
            resolution=[w, h], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.08))
        self.log("world/camera/rgb", rr.Image(obs.rgb).compress(jpeg_quality=90))
        depth = obs.depth.astype(np.float32)
        lo, hi = value_range(depth, depth > 0)
        self.log("world/camera/depth", rr.DepthImage(depth, meter=1.0, colormap="turbo", depth_range=(lo, hi)))
        log_scale(self.log, "world/camera/depth/scale", lo, hi, w, h, cv2.COLORMAP_TURBO, " m", inside=True)
        points, colors = obs.points, obs.colors
        if len(points) > self.points_max:
            keep = np.sort(self._rng.choice(len(points), self.points_max, replace=False))
            points, colors = points[keep], colors[keep]
        self.log("world/points", rr.Points3D(points, colors=colors, radii=0.0015))

    def _log_heightmap(self, obs) -> None:
        hm = obs.heightmap
        rgb = (np.clip(hm[:3].transpose(1, 2, 0), 0, 1) * 255).astype(np.uint8)
        self.log("heightmap/rgb", rr.Image(rgb))
        height = hm[3].astype(np.float32)
        lo, hi = value_range(height)
        self.log("heightmap/height", rr.DepthImage(height, meter=1.0, colormap="viridis", depth_range=(lo, hi)))
        log_scale(self.log, "heightmap/height/scale", lo, hi, A.HEIGHTMAP_SHAPE[1], A.HEIGHTMAP_SHAPE[0],
                  cv2.COLORMAP_VIRIDIS, " m")
        self.log("heightmap/mask", rr.AnnotationContext(MASK_CLASSES), static=False)
        self.log("heightmap/mask", rr.SegmentationImage(obs.mask.astype(np.uint8)))

    def _fit_q_plot(self, q: float | None) -> None:
        """Widens the Q plot's y range to take ``q`` in (the blueprint is sent again only when it grows)."""
        if q is None or not np.isfinite(q):
            return
        lo, hi = self._q_range or (q, q)
        lo, hi = min(lo, q), max(hi, q)
        if self._q_range is not None and self._q_range[0] <= lo and hi <= self._q_range[1]:
            return
        pad = max(0.05 * (hi - lo), 0.02)
        self._q_range = (lo - pad, hi + pad)
        self.stream.send_blueprint(default_blueprint(self.station.X_W_source_bin.translation(), self._q_range))

    def log_outcome(self, index: int, action, info: dict) -> str:
        """After ``env.step``: the validation result and what happened; returns the outcome text."""
        self.flush_motion()
        self.snapshot()
        self._time(index)
        outcome = describe_outcome(action, info)
        level = rr.TextLogLevel.INFO if (info.get("success") or info.get("effective")) else rr.TextLogLevel.WARN
        validation = "ok" if info.get("feasible") else f"rejected: {info.get('reason')}"
        q_text = f"{action.q_value:.3f}" if action.q_value is not None else "n/a"
        self.log("log/actions", rr.TextLog(
            f"#{index} {action.describe()} Q={q_text} | validation {validation} | {outcome}", level=level))
        if not info.get("feasible"):
            plan = info.get("plan")
            if plan is not None:
                p = plan.target.translation()
                self.log("world/decision/rejected", rr.Points3D([p], radii=0.008, colors=[(230, 40, 40)],
                                                                labels=[f"rejected: {info.get('reason')}"]))
        self._successes = int(info.get("successful_grasps", self._successes))
        left = int(info.get("objects_left", 0))
        n = max(self._objects_at_start, 1)
        self.log("metrics/successes", rr.Scalars(float(self._successes)))
        self.log("metrics/objects_left", rr.Scalars(float(left)))
        self.log("metrics/clearance", rr.Scalars(100.0 * (self._objects_at_start - left) / n))
        return outcome

    def log_event(self, text: str, level: str = "ERROR") -> None:
        """A safety event or a stop (the arm held, a refused motion, the operator's stop), on ``log/safety``."""
        self._time(self._last_decision + 1)
        self.log("log/safety", rr.TextLog(text, level=getattr(rr.TextLogLevel, level)))

    def end_session(self, summary: dict) -> None:
        """The last row, one step past the last decision on the ``decision`` timeline with the cell as it
        ended, so stepping through decisions ends on the final bin."""
        if self.station is not None:
            self.snapshot(self._last_decision + 1)
        self._time(self._last_decision + 1)
        text = ", ".join(f"{k}={v}" for k, v in summary.items() if k != "recording")
        self.log("log/actions", rr.TextLog(f"session ended: {text}", level=rr.TextLogLevel.INFO))

    # ------------------------------------------------------------------ closing
    def _finish_sinks(self) -> None:
        try:
            self.stream.flush(timeout_sec=30.0)
        except RuntimeError as e:  # a viewer that never answered: the file sink is still complete
            print(f"rerun: could not deliver to the viewer: {e}", file=sys.stderr)
        try:
            self.stream.disconnect()
        except RuntimeError as e:
            print(f"rerun: {e}", file=sys.stderr)
        if self._tmp is not None:
            for _ in range(50):  # the file sink finishes on its own thread
                if self._tmp.exists():
                    break
                time.sleep(0.05)

    def close(self) -> Path | None:
        """Flushes, closes the sinks and renames the file into place; returns its path."""
        if self._closed:
            return self.path
        self._closed = True
        if self.station is not None:
            self.flush_motion()
        self._finish_sinks()
        if self._tmp is not None:
            if not self._tmp.exists():
                raise OSError(f"{self.path}: the recording was not written (no {self._tmp.name})")
            os.replace(self._tmp, self.path)
        return self.path

    def discard(self) -> None:
        """Closes the sinks and deletes what was recorded, leaving any file already at ``path`` as it was
        (for a session that never started: a failed run must not replace a good recording)."""
        if self._closed:
            return
        self._closed = True
        self._finish_sinks()
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> SessionRecorder:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is not None and self._tmp is not None and not self._closed:
            # Keep what was recorded up to the error: it is still a valid (shorter) recording.
            pass
        self.close()
