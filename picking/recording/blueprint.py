"""The viewer's layout: the 3D cell beside the 2D views, the action log and plots below."""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb

from picking.action_space import HEIGHTMAP_SHAPE

from .geometry import SCALE_MARGIN

# Where the 3D view's eye starts, from the source bin's centre: just beyond its far (+x) wall and high above
# the rim, looking steeply down into the bin, so objects against any wall show over the walls and the arm
# (which comes from -x to the observation pose above the bin) does not stand between the eye and the bin.
EYE_FROM_BIN = (0.22, -0.08, 0.95)
LOOK_INTO_BIN = (-0.02, 0.0, 0.0)


def default_blueprint(source_bin=None, q_range: tuple[float, float] | None = None) -> rrb.Blueprint:
    """3D cell beside a grid of the 2D views; the action log and the session's plots below. With
    ``source_bin`` (the source bin's position in the world) the 3D view opens looking into that bin; with
    ``q_range`` the Q plot's y axis spans it (the recorder widens it to every chosen Q)."""
    rows, cols = HEIGHTMAP_SHAPE  # every map's view frames the map and the colour scale under it
    map_bounds = rrb.VisualBounds2D(x_range=[0, cols], y_range=[0, rows * (1 + SCALE_MARGIN)])
    images = rrb.Grid(
        rrb.Spatial2DView(origin="world/camera", contents=["$origin", "$origin/rgb"], name="Wrist RGB"),
        rrb.Spatial2DView(origin="world/camera", contents=["$origin", "$origin/depth/**"], name="Wrist depth (m)"),
        rrb.Spatial2DView(origin="heightmap/rgb", name="Heightmap RGB (row = bin x, col = bin y)", visual_bounds=map_bounds),
        rrb.Spatial2DView(origin="heightmap/height", name="Heightmap height (m above table)", visual_bounds=map_bounds),
        rrb.Spatial2DView(origin="heightmap/mask", name="Object mask", visual_bounds=map_bounds),
        # One colour scale over both maps; grey cells are infeasible.
        rrb.Spatial2DView(origin="q/grasp", name="Q grasp (grey: infeasible)", visual_bounds=map_bounds),
        rrb.Spatial2DView(origin="q/shift", name="Q shift (grey: infeasible)", visual_bounds=map_bounds),
        grid_columns=2,
    )
    plots = rrb.Grid(
        rrb.TimeSeriesView(origin="metrics", contents=["$origin/clearance"], name="Clearance %"),
        rrb.TimeSeriesView(origin="metrics", contents=["$origin/successes", "$origin/objects_left"],
                           name="Successful grasps, objects left"),
        rrb.TimeSeriesView(origin="metrics", contents=["$origin/q_chosen"], name="Q of the chosen action",
                           axis_y=rrb.ScalarAxis(range=q_range, zoom_lock=False) if q_range else None),
        rrb.TimeSeriesView(origin="metrics", contents=["$origin/hand_width"], name="Hand width (m)"),
        rrb.TimeSeriesView(origin="robot/joints", contents=["$origin/position_measured", "$origin/position_commanded"],
                           name="Joints (rad): measured, commanded"),
        rrb.TimeSeriesView(origin="robot/joints", contents=["$origin/torque_commanded", "$origin/torque_measured"],
                           name="Joint torques (N m): commanded, measured"),
        grid_columns=2,
    )
    # The depth image under the camera's pinhole would also be drawn as a second cloud in 3D.
    eye = None
    if source_bin is not None:
        centre = np.asarray(source_bin, dtype=float)
        eye = rrb.EyeControls3D(position=centre + EYE_FROM_BIN, look_target=centre + LOOK_INTO_BIN,
                                eye_up=(0.0, 0.0, 1.0))
    cell = rrb.Spatial3DView(origin="world", contents=["+ $origin/**", "- $origin/camera/depth/**"], name="Cell",
                             eye_controls=eye)
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(cell, images, column_shares=[3, 2]),
            rrb.Horizontal(rrb.TextLogView(origin="log", name="Actions"), plots, column_shares=[1, 1]),
            row_shares=[5, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),
    )
