"""The real cell: the Panda and the Franka Hand over Drake LCM (drake-franka-driver), the wrist D415 through
pyrealsense2, and the safety limits that keep them in bounds (docs/hardware.md).

``config`` (the scene's ``hardware:`` section) imports nothing heavy; the station, the camera adapter and the
simulated robot side are imported from their modules (``picking.hardware.station``, ``.realsense``,
``.robot_side``) so that loading a scene needs neither LCM nor librealsense.
"""
