%YAML:1.0
---
image_width: 1920
image_height: 1200
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 2050.048, 0., 963.5999999999999, 0., 2050.8680191999997, 596.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.085, 0.11, 0.0003, -0.0002, 0. ]
