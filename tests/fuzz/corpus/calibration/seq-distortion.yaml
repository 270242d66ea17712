%YAML:1.0
---
image_width: 800
image_height: 600
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 700., 0., 400., 0., 700., 300., 0., 0., 1. ]
distortion_coefficients: [ 0.1, -0.02, 0., 0., 0.001 ]
