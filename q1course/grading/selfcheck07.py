"""Self-checks of exercise 07 (depth and point clouds), on public cases only.

Like :mod:`q1course.grading.selfcheck`: each check prints what it gave the student's function,
what came back and what was expected of it, then a verdict; it never raises. The grader's
hidden frames are different ones.
"""

import math

import numpy as np

from .selfcheck import _run


def _lens_depth():
    """A 4 x 3 depth image with a hole, on a camera with fx != fy and an off-centre axis."""
    depth = np.array([[1.0, 2.0, np.nan, 1.5], [np.inf, 0.5, 1.0, 2.5], [3.0, 0.0, 1.2, -np.inf]])
    return depth, 100.0, 80.0, 1.5, 1.0


def check_backproject(backproject):
    """Self-check for ``backproject(depth, fx, fy, cx, cy) -> (N, 3)``."""
    depth, fx, fy, cx, cy = _lens_depth()
    rows, cols = np.nonzero(np.isfinite(depth) & (depth > 0))
    z = depth[rows, cols]
    truth = np.column_stack(((cols - cx) * z / fx, (rows - cy) * z / fy, z))
    _run(
        "backproject on a 4x3 depth image",
        "depth rows [1, 2, nan, 1.5], [inf, 0.5, 1, 2.5], "
        "[3, 0, 1.2, -inf]; fx=100, fy=80, cx=1.5, cy=1",
        backproject,
        (depth, fx, fy, cx, cy),
        [
            (
                "a float array of shape (8, 3): NaN, +-inf and 0 skipped",
                lambda v: isinstance(v, np.ndarray) and v.shape == (8, 3),
            ),
            (
                "row 0 is pixel (u=0, v=0), z=1: (-0.015, -0.0125, 1)",
                lambda v: np.allclose(v[0], [-0.015, -0.0125, 1.0]),
            ),
            (
                "x grows to the right, y downwards, z is the depth itself",
                lambda v: np.allclose(v, truth),
            ),
        ],
    )


def check_pick_ball_cluster(pick_ball_cluster):
    """Self-check for ``pick_ball_cluster(labels, red) -> int | None``."""
    labels = np.array([0, 0, 0, 0, 1, 1, 1, -1, -1, -1, -1, -2, -2])
    red = np.array([0, 0, 1, 0, 1, 1, 0, 1, 1, 1, 1, 1, 1], bool)
    _run(
        "pick_ball_cluster on 13 points",
        "labels [0,0,0,0, 1,1,1, -1,-1,-1,-1, -2,-2], red in "
        "cluster 0: 1, cluster 1: 2, noise: 4, floor: 2",
        pick_ball_cluster,
        (labels, red),
        [
            ("cluster 1 (most red points; noise and floor never count)", lambda v: v == 1),
        ],
    )
    _run(
        "pick_ball_cluster without red clusters",
        "the same labels, red only in noise",
        pick_ball_cluster,
        (labels, labels == -1),
        [("None", lambda v: v is None)],
    )


def _cap(centre, radius, count, seed):
    """Points on the camera-facing cap of a sphere, spread evenly over its image."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1, 1, (count, 2))
    u = u[(u**2).sum(axis=1) < 1] * radius
    return centre + np.column_stack((u, -np.sqrt(radius**2 - (u**2).sum(axis=1))))


def check_ball_position(ball_position):
    """Self-check for ``ball_position(points, radius) -> (x, y, z)``."""
    centre = np.array([-0.2, 0.03, 0.9])
    surface = _cap(centre, 0.04, 60, seed=7)
    mean_error = 100 * np.linalg.norm(surface.mean(axis=0) - centre)
    _run(
        "ball_position on the visible cap of a 4 cm ball",
        f"{len(surface)} points, ball centre "
        f"(-0.2, 0.03, 0.9) m (their mean is {mean_error:.1f} cm off)",
        ball_position,
        (surface, 0.04),
        [
            ("a tuple (x, y, z) of 3 numbers", lambda v: len(v) == 3),
            ("within 1 cm of the centre", lambda v: math.dist(v, centre) < 0.01),
            (
                "behind the visible surface (z larger than every point's)",
                lambda v: v[2] > surface[:, 2].max(),
            ),
        ],
    )
