"""The ChArUco calibration board: its specification, its printable image, and its model in the simulated
cell (a textured quad that Drake's RenderEngineVtk renders, welded to the source bin).

The quad's frame has z out of the printed face; the board (OpenCV's ChArUco frame: origin at the top-left
corner, x right, y down the image, z into the face) is ``X_QUAD_BOARD`` in it. The cell
(:mod:`picking.cell`) adds the board; the calibration procedure (:mod:`picking.calibration`) measures it.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from pydrake.all import RigidTransform, RotationMatrix

X_QUAD_BOARD = RigidTransform(RotationMatrix.MakeXRotation(np.pi))  # OpenCV's board frame in the quad's


@dataclasses.dataclass(frozen=True)
class BoardSpec:
    squares: tuple[int, int] = (7, 5)  # squares along x and y
    square: float = 0.03  # m, side of one chessboard square
    marker: float = 0.022  # m, side of the ArUco marker inside a white square
    dictionary: str = "DICT_5X5_100"

    def board(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(self.squares, self.square, self.marker, dictionary)

    @property
    def size(self) -> tuple[float, float]:
        """Printed size (x, y), m."""
        return self.squares[0] * self.square, self.squares[1] * self.square

    def image(self, pixels_per_m: float = 4000.0) -> np.ndarray:
        """The board as a greyscale image, exactly the board's size (no margin)."""
        w, h = (int(round(v * pixels_per_m)) for v in self.size)
        return self.board().generateImage((w, h), marginSize=0)


def write_board_mesh(folder, spec: BoardSpec, pixels_per_m: float = 3000.0):
    """Writes ``board.png``, ``board.mtl`` and ``board.obj`` into ``folder`` and returns the OBJ's path: one
    quad of the board's size in the x-y plane of its frame, the printed face towards +z, the image's
    top-left corner at the origin and its top edge along +x (so the image's rows run along -y)."""
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "board.png"), spec.image(pixels_per_m))
    (folder / "board.mtl").write_text("newmtl board\nKa 1 1 1\nKd 1 1 1\nmap_Kd board.png\n")
    w, h = spec.size
    # Counter-clockwise seen from +z (the front face); texture v = 1 is the image's top row.
    (folder / "board.obj").write_text(
        "mtllib board.mtl\n"
        f"v 0 0 0\nv {w} 0 0\nv {w} {-h} 0\nv 0 {-h} 0\n"
        "vt 0 1\nvt 1 1\nvt 1 0\nvt 0 0\nvn 0 0 1\nusemtl board\n"
        "f 1/1/1 4/4/1 3/3/1 2/2/1\n")
    return folder / "board.obj"


# ---------------------------------------------------------------------------- the board in the simulated cell
BOARD_LIFT = 0.001  # m above the bin floor (no z-fighting with the floor's face)


def board_spec(board) -> BoardSpec:
    """The :class:`BoardSpec` of a scene's ``board`` section (:class:`picking.scenario.Board`)."""
    return BoardSpec(tuple(int(v) for v in board.squares), float(board.square), float(board.marker))


def X_bin_quad(board) -> RigidTransform:
    """The board mesh's frame in the source bin frame: its centre at ``board.xy``, turned by ``board.yaw_deg``."""
    w, h = board_spec(board).size
    centre = RigidTransform(RotationMatrix.MakeZRotation(np.radians(board.yaw_deg)),
                            [board.xy[0], board.xy[1], BOARD_LIFT])
    return centre @ RigidTransform([-w / 2, h / 2, 0.0])


def X_bin_board(board) -> RigidTransform:
    """OpenCV's board frame (what :func:`board_pose` measures) in the source bin frame."""
    return X_bin_quad(board) @ X_QUAD_BOARD


def add_board(plant, parser, bin_frame, board) -> None:
    """Adds the scene's board to ``plant`` (visual only: nothing collides with a printed sheet), welded to
    the source bin's frame. Its mesh files are written once per board into the temp folder."""
    import contextlib
    import hashlib
    import os
    import tempfile
    from pathlib import Path

    spec = board_spec(board)
    key = hashlib.sha256(repr(spec).encode()).hexdigest()[:12]
    folder = Path(tempfile.gettempdir()) / "picking-boards" / key
    if not (folder / "board.obj").is_file():
        staging = Path(tempfile.mkdtemp(prefix=f"{key}.", dir=folder.parent if folder.parent.is_dir() else None))
        write_board_mesh(staging, spec)
        folder.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(OSError):  # another process may have won the race: its copy is the same
            os.replace(staging, folder)
    sdf = ('<?xml version="1.0"?><sdf version="1.9"><model name="calibration_board"><link name="board">'
           f'<visual name="face"><geometry><mesh><uri>file://{folder / "board.obj"}</uri></mesh></geometry>'
           "</visual></link></model></sdf>")
    (model,) = parser.AddModelsFromString(sdf, "sdf")
    plant.WeldFrames(bin_frame, plant.GetFrameByName("board", model), X_bin_quad(board))
