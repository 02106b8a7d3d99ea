"""The viewer's layout: the 3D cell beside the 2D views, the action log and plots below."""

from __future__ import annotations

import rerun.blueprint as rrb


# --------------------------------------------------------------------------- blueprint
def default_blueprint() -> rrb.Blueprint:
    """3D cell beside a grid of the 2D views; the action log and the session's plots below."""
    images = rrb.Grid(
        rrb.Spatial2DView(origin="world/camera", contents=["$origin", "$origin/rgb"], name="Wrist RGB"),
        rrb.Spatial2DView(origin="world/camera", contents=["$origin", "$origin/depth"], name="Wrist depth"),
        rrb.Spatial2DView(origin="heightmap/rgb", name="Heightmap RGB (row = bin x, col = bin y)"),
        rrb.Spatial2DView(origin="heightmap/height", name="Heightmap height (m above table)"),
        rrb.Spatial2DView(origin="heightmap/mask", name="Object mask"),
        rrb.Spatial2DView(origin="q/grasp", name="Q grasp"),
        rrb.Spatial2DView(origin="q/shift", name="Q shift"),
        grid_columns=2,
    )
    plots = rrb.Grid(
        rrb.TimeSeriesView(origin="metrics", contents=["$origin/clearance"], name="Clearance %"),
        rrb.TimeSeriesView(origin="metrics", contents=["$origin/successes", "$origin/objects_left"],
                           name="Successful grasps, objects left"),
        rrb.TimeSeriesView(origin="metrics", contents=["$origin/q_chosen"], name="Q of the chosen action"),
        rrb.TimeSeriesView(origin="metrics", contents=["$origin/hand_width"], name="Hand width (m)"),
        grid_columns=2,
    )
    # The depth image under the camera's pinhole would also be drawn as a second cloud in 3D.
    cell = rrb.Spatial3DView(origin="world", contents=["+ $origin/**", "- $origin/camera/depth"], name="Cell")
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
