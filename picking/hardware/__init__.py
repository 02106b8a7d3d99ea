"""The real cell: the arm and the Franka Hand over Drake LCM (drake-franka-driver) or through franky, the
wrist D415 through pyrealsense2, and the safety limits that keep them in bounds (docs/hardware.md).

``config`` (the scene's ``hardware:`` section) imports nothing heavy; the stations, the camera adapter and
the simulated robot side are imported from their modules (``picking.hardware.station``, ``.franky``,
``.realsense``, ``.robot_side``) so that loading a scene needs neither LCM, franky nor librealsense.
"""
