"""Rerun recordings of bin sessions: the cell in 3D as it moves, and every decision the policy takes.

:class:`SessionRecorder` wraps one ``rr.RecordingStream`` (so several can coexist in one process) that
writes an ``.rrd`` file (to a temporary name, renamed into place by :meth:`SessionRecorder.close`, so a
reader never sees half a file) and/or streams to a viewer (``spawn`` or ``connect``).

Entity tree::

    world                         right-handed, z up (the station's world = robot base frame)
      robot/<body>                arm, hand, fingers and the D415: a Transform3D per body, its shapes below
      cell/<body>                 table, source_bin, place_bin (static)
      objects/<model>             the session's objects (moving)
      camera                      X_WC + Pinhole at each capture; camera/rgb, camera/depth images
      points                      the capture's point cloud (world frame, subsampled)
      decision/target             chosen TCP pose: Transform3D + axes (+ fingers at the planned opening)
      decision/plan               pre -> target -> end -> retreat as a line strip
      decision/rejected           candidates rejected before the choice, labelled with the reason
    heightmap/rgb|height|mask     the policy's input; heightmap/rgb/{chosen,plan,rejected} overlays
    q/grasp, q/shift              Q-maps (or, for policies without them, batch-feasibility maps)
      q/<prim>/chosen, best       chosen pixel (on the chosen primitive), argmax of each map
    log/actions                   TextLog: one line per decision, rejection and outcome
    metrics/successes, clearance, objects_left, q_chosen   per decision
    metrics/hand_width            per control tick
    robot/joints/position_measured, position_commanded, torque_commanded, torque_measured
                                  7 series each, per control tick, where the station has the port (torque
                                  measured: the real arm only); world/robot/tcp_commanded: the commanded TCP
    robot/hand/external_force     6 series (force N, torque N m at the hand, base frame): franky's estimate
    log/safety                    TextLog: safety events and stops (the arm held, a refused motion)

Depth, height and Q-maps each carry a colour scale (``<image>/scale`` and ``<image>/scale/labels``) with the
range of that capture (one range over both Q-maps); the Q plot's y range is widened to every chosen Q.

Timelines: ``sim_time`` (simulated seconds) carries everything; ``decision`` (the action index) carries
the per-decision data and a snapshot of the cell at the capture, so stepping ``decision`` shows what the
policy saw, then its outcome; the session's end (and the cell as it ended) is one step past the last action.
Motion between captures (every 10 ms control tick) is on ``sim_time`` only.

Modules: :mod:`.session` (the recorder), :mod:`.decisions` (rejected candidates, stand-in maps, outcome
lines, a decision's views), :mod:`.geometry` (shapes, poses, colour maps), :mod:`.blueprint` (the viewer's layout) and
:mod:`.tools` (the rerun binary and its rrd tools).
"""

from .blueprint import default_blueprint
from .decisions import CandidateLog, describe_outcome, feasibility_maps
from .geometry import colorize, shape_archetype, world_to_pixel
from .session import SessionRecorder
from .tools import check_record_path, entity_paths, rerun_executable, verify_recording

__all__ = [
    "CandidateLog",
    "SessionRecorder",
    "check_record_path",
    "colorize",
    "default_blueprint",
    "describe_outcome",
    "entity_paths",
    "feasibility_maps",
    "rerun_executable",
    "shape_archetype",
    "verify_recording",
    "world_to_pixel",
]
