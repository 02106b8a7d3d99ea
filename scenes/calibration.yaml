# The cell with a ChArUco board on the source bin's floor and the D415's colour stream at 1280 x 720 (the
# same ~65 deg horizontal field), for `picking-cli calibrate`. Calibration never resets the station, so the
# one object stays parked out of view.
name: calibration
objects:
  count: [1, 1]
camera:
  width: 1280
  height: 720
board:
  enabled: true
