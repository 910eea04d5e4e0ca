#!/usr/bin/env python3
"""Reference pixels of the three lens models, computed by OpenCV itself.

Prints the Rust constants of stitching/tests/lens_reference.rs: per model,
a camera (K, distortion, pose as OpenCV's rvec/tvec) and world points with
the pixels OpenCV projects them to:

- plumb_bob and rational_polynomial: cv2.projectPoints (calib3d; the
  rational model as the 8-coefficient vector k1, k2, p1, p2, k3, k4, k5, k6,
  no flags needed: projectPoints uses every coefficient it is given);
- equidistant: cv2.fisheye.projectPoints (K with alpha = 0, D = k1..k4).

Not run by CI. To regenerate:

    python3 -m venv /tmp/cv && /tmp/cv/bin/pip install opencv-python-headless numpy
    /tmp/cv/bin/python stitching/tests/data/lens_reference.py

The world points are chosen by their direction in the camera frame (angle
off the optical axis theta, azimuth phi, depth), from the centre of the
image out past its corners, and carried into the world frame through the
inverse of the pose, so that the test exercises the pose as well.
"""

import math

import cv2
import numpy as np

# (name, image size, fx, fy, cx, cy, model, coefficients, rvec, tvec,
#  (theta_deg, phi_deg, depth_m) per point)
CAMERAS = [
    (
        "PLUMB_BOB",
        (1280, 720), 700.5, 702.25, 641.3, 358.2,
        "plumb_bob", [-0.3, 0.09, 0.001, -0.0007, -0.01],
        [3.05, 0.04, -0.3], [-2.1, 1.3, 2.9],
        [(0.0, 0.0, 2.9), (1e-7, 33.0, 2.9), (10.0, 200.0, 3.1), (25.0, 75.0, 3.0),
         (35.0, 330.0, 3.4), (42.0, 150.0, 3.6), (46.0, 215.0, 4.0)],
    ),
    (
        "RATIONAL_POLYNOMIAL",
        (1280, 960), 640.25, 639.5, 643.7, 476.1,
        "rational_polynomial", [0.6, 0.05, 0.0008, -0.0004, 0.0015, 0.95, 0.15, 0.006],
        [3.0, -0.05, 0.7], [1.2, -0.4, 2.6],
        [(0.0, 0.0, 2.6), (1e-7, 290.0, 2.6), (15.0, 20.0, 2.7), (35.0, 130.0, 3.1),
         (50.0, 250.0, 4.0), (60.0, 300.0, 5.2), (68.0, 35.0, 7.0)],
    ),
    (
        "EQUIDISTANT",
        (1280, 960), 611.4, 610.9, 642.3, 477.8,
        "equidistant", [0.021, -0.0074, 0.0011, -0.00013],
        [3.1, 0.02, -1.2], [0.5, 2.2, 2.5],
        [(0.0, 0.0, 2.5), (1e-7, 120.0, 2.5), (20.0, 315.0, 2.7), (45.0, 80.0, 3.5),
         (60.0, 170.0, 5.0), (70.0, 235.0, 7.3), (75.0, 40.0, 9.7), (85.0, 100.0, 28.0)],
    ),
]


def rust(x):
    return repr(float(x))


def main():
    print(f"// OpenCV {cv2.__version__}, numpy {np.__version__}")
    for name, size, fx, fy, cx, cy, model, coeffs, rvec, tvec, directions in CAMERAS:
        k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        rvec = np.array(rvec, dtype=np.float64).reshape(3, 1)
        tvec = np.array(tvec, dtype=np.float64).reshape(3, 1)
        rotation, _ = cv2.Rodrigues(rvec)
        world = []
        for theta_deg, phi_deg, depth in directions:
            theta, phi = math.radians(theta_deg), math.radians(phi_deg)
            r = math.tan(theta)
            in_camera = np.array([r * math.cos(phi), r * math.sin(phi), 1.0]) * depth
            # camera = R world + t, so world = R^T (camera - t).
            world.append(rotation.T @ (in_camera - tvec.ravel()))
        world = np.array(world, dtype=np.float64).reshape(-1, 1, 3)
        d = np.array(coeffs, dtype=np.float64)
        if model == "equidistant":
            pixels, _ = cv2.fisheye.projectPoints(world, rvec, tvec, k, d.reshape(4, 1))
        else:
            pixels, _ = cv2.projectPoints(world, rvec, tvec, k, d)
        pixels = pixels.reshape(-1, 2)
        print(f"const {name}: Reference = Reference {{")
        print(f"    size_px: [{size[0]}, {size[1]}],")
        print(f"    k: [{rust(fx)}, {rust(fy)}, {rust(cx)}, {rust(cy)}],")
        print(f"    model: {model!r},".replace("'", '"'))
        print(f"    coefficients: &[{', '.join(rust(c) for c in coeffs)}],")
        print(f"    rvec: [{', '.join(rust(v) for v in rvec.ravel())}],")
        print(f"    tvec: [{', '.join(rust(v) for v in tvec.ravel())}],")
        print("    points: &[")
        for w, p, (theta_deg, _, _) in zip(world.reshape(-1, 3), pixels, directions):
            print(f"        // {theta_deg:g} degrees off axis")
            print(f"        ([{', '.join(rust(v) for v in w)}], [{rust(p[0])}, {rust(p[1])}]),")
        print("    ],")
        print("};")


if __name__ == "__main__":
    main()
