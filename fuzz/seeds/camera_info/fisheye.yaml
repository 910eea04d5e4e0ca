image_width: 1280
image_height: 960
camera_name: fisheye
camera_matrix:
  rows: 3
  cols: 3
  data: [600, 0, 641.7, 0, 599.6, 478.3, 0, 0, 1]
distortion_model: equidistant
distortion_coefficients:
  rows: 1
  cols: 4
  data: [0.021, -0.0074, 0.0011, -0.00013]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [600, 0, 641.7, 0, 0, 599.6, 478.3, 0, 0, 0, 1, 0]
