"""Exercise 07 (depth and point clouds): back-projection, the ball's cluster, the ball's centre.

Every case is a hidden frame rendered in the grader's process: ``backproject`` is compared with
:func:`q1course.camera.backproject` (itself tested against MuJoCo's geometry), the cluster pick
with :func:`q1course.points.pick_ball_cluster` on the frame's DBSCAN labels, and the ball's
centre with the simulator's ground truth, in metres.
"""

import functools
import math

import numpy as np

from q1course import camera, points, sim, vision

from .checks import number
from .tasks import Case, Task, describe, load_cases

LESSON = "07_depth_and_point_clouds"
CENTRE_TOLERANCE = 0.01
"""Metres the ball's centre may be off (the visible surface's mean is ~2.7 cm off)."""


@functools.cache
def _data():
    return load_cases(LESSON)


def _frame(spec):
    """(colour, depth, intrinsics, world-truth helper) of one hidden frame."""
    with sim.World(
        seed=spec["seed"], scenario=spec["scenario"], width=spec["width"], height=spec["height"]
    ) as world:
        if "ball" in spec:
            distance, bearing = spec["ball"]
            world.place_robot(0.0, 0.0, 0.0)
            world.place_ball(
                distance * math.cos(math.radians(bearing)),
                distance * math.sin(math.radians(bearing)),
            )
        depth = world.render_depth(
            noise=spec.get("noise", 0.0), dropout=spec.get("dropout", 0.0), seed=spec["seed"]
        )
        pose = world.robot_pose()
        world_from_camera = (
            camera.Transform.planar(pose.x, pose.y, pose.yaw, world.wheel_radius)
            @ camera.Q1_BASE_FROM_CAMERA
        )
        truth = world_from_camera.inverse().apply(world.ball_position())
        return world.render(), depth, world.intrinsics, truth


def _label(spec):
    ball = f", ball {spec['ball'][0]} m at {spec['ball'][1]} deg" if "ball" in spec else ""
    noise = f", noise {spec['noise']} m" if spec.get("noise") else ""
    dropout = f", {spec['dropout']:.0%} drop-outs" if spec.get("dropout") else ""
    return f"{spec['scenario']} seed {spec['seed']}, {spec['width']}x{spec['height']}{ball}{noise}{dropout}"


def _backproject_cases():
    cases = []
    for spec in _data()["backproject"]:
        _, depth, lens, _ = _frame(spec)
        cases.append(
            Case(
                _label(spec),
                (depth, lens.fx, lens.fy, lens.cx, lens.cy),
                camera.backproject(depth, lens),
            )
        )
    return cases


def _check_backproject(value, case):
    expected = case.expected
    if not isinstance(value, np.ndarray) or value.dtype.kind != "f":
        return f"returned {describe(value)}; a float array (N, 3) of metres was expected"
    if value.ndim != 2 or value.shape[1] != 3:
        return f"returned shape {value.shape}; (N, 3) was expected, one row (x, y, z) per pixel"
    if value.shape != expected.shape:
        return (
            "returned a different number of points than the frame has valid pixels "
            "(skip NaN, +-inf and 0 depths, keep every other pixel)"
        )
    error = np.abs(value - expected).max(initial=0.0)
    if not error <= 1e-6:
        return (
            "points differ from the pinhole back-projection by more than 1e-6 m (order: row-major)"
        )
    return None


def _pick_cases():
    cases = []
    for spec in _data()["pick_ball_cluster"]["frames"]:
        bgr, depth, lens, _ = _frame(spec)
        frame = points.segment(depth, lens, vision.clean_mask(vision.hsv_mask(bgr)))
        cases.append(
            Case(
                _label(spec),
                (frame.labels, frame.red),
                points.pick_ball_cluster(frame.labels, frame.red),
            )
        )
    for label, labels, red in _data()["pick_ball_cluster"]["small"]:
        labels, red = np.array(labels), np.array(red, bool)
        cases.append(Case(label, (labels, red), points.pick_ball_cluster(labels, red)))
    return cases


def _check_pick(value, case):
    if case.expected is None:
        return None if value is None else f"returned {describe(value)}; None was expected"
    if value is None:
        return "returned None, but a cluster has red points"
    if isinstance(value, bool) or not isinstance(value, int):
        return f"returned {describe(value)}; an int label was expected"
    if value < 0:
        return "returned a negative label: noise (-1) and floor (-2) points are no cluster"
    return None if value == case.expected else "not the cluster with the most red points"


def _position_cases():
    cases = []
    for spec in _data()["ball_position"]:
        bgr, depth, lens, truth = _frame(spec)
        ball = points.find_ball_3d(bgr, depth, lens)
        cases.append(
            Case(_label(spec), (ball.points, sim.BALL_RADIUS), tuple(float(c) for c in truth))
        )
    return cases


def _check_position(value, case):
    if not isinstance(value, list) or len(value) != 3 or any(number(v) is None for v in value):
        return f"returned {describe(value)}; a tuple (x, y, z) of finite metres was expected"
    if math.dist([number(v) for v in value], case.expected) > CENTRE_TOLERANCE:
        return (
            f"more than {100 * CENTRE_TOLERANCE:g} cm from the ball's true centre "
            "(the mean of the visible surface lies in front of the centre)"
        )
    return None


TASKS = (
    Task(
        "07.backproject",
        "backproject",
        3,
        _backproject_cases,
        _check_backproject,
        forbidden=(
            "q1course.camera.backproject",
            "q1course.points.segment",
            "q1course.points.find_ball_3d",
            "open3d.geometry.PointCloud",
        ),
    ),  # its create_from_depth_image does it
    Task(
        "07.pick_ball_cluster",
        "pick_ball_cluster",
        2,
        _pick_cases,
        _check_pick,
        forbidden=("q1course.points.pick_ball_cluster", "q1course.points.find_ball_3d"),
    ),
    Task(
        "07.ball_position",
        "ball_position",
        3,
        _position_cases,
        _check_position,
        forbidden=("q1course.points.fit_sphere", "q1course.points.find_ball_3d"),
    ),
)
