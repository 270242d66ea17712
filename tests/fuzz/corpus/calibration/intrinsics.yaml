%YAML:1.0
---
calibration_time: "2026-12-18T21:00:00Z"
image_width: 1936
image_height: 1216
board_width: 9
board_height: 6
square_size: 2.5000000000000001e-02
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1380., 0., 975.29999999999995, 0., 1380., 601.79999999999995, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.10000000000000001, 2.0000000000000000e-02, 2.0000000000000001e-04,
       -1.4999999999999999e-04, 0. ]
avg_reprojection_error: 2.1e-01
per_view_reprojection_errors: !!opencv-matrix
   rows: 2
   cols: 1
   dt: d
   data: [ 0.2, 0.22 ]
views:
   - "board-01.png"
   - "board-02.png"
