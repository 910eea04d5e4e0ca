image_width: 1280
image_height: 960
camera_name: wide
camera_matrix:
  rows: 3
  cols: 3
  data: [640.25, 0, 643.7, 0, 639.5, 476.1, 0, 0, 1]
distortion_model: rational_polynomial
distortion_coefficients:
  rows: 1
  cols: 8
  data: [0.6, 0.05, 0.0008, -0.0004, 0.0015, 0.95, 0.15, 0.006]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [640.25, 0, 643.7, 0, 0, 639.5, 476.1, 0, 0, 0, 1, 0]
