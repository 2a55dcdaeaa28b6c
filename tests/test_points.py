"""q1course.points: Open3D's DBSCAN against scikit-learn's, the floor against MuJoCo's, the
ball's centre against the simulator's ground truth and against a closed-form sphere."""

import math

import numpy as np
import pytest
from sklearn.cluster import DBSCAN

from q1course import camera, points, sim
from q1course.camera import Intrinsics


def _same_partition(a, b):
    """True when labels ``a`` and ``b`` group the points the same way (noise as noise)."""
    pairs = set(zip(a.tolist(), b.tolist()))
    forward, backward = {}, {}
    for x, y in pairs:
        if forward.setdefault(x, y) != y or backward.setdefault(y, x) != x:
            return False
    return all((x < 0) == (y < 0) for x, y in pairs)


def _camera_truth(w):
    """The ball's centre in the optical frame, from MuJoCo's camera pose."""
    cid = w.model.camera("q1_camera").id
    rel = w.data.cam_xmat[cid].reshape(3, 3).T @ (w.ball_position() - w.data.cam_xpos[cid])
    return rel * np.array([1.0, -1.0, -1.0])


@pytest.fixture(scope="module")
def world():
    with sim.World(seed=1, scenario="distractor", width=320, height=240) as w:
        yield w


@pytest.mark.parametrize("seed, scenario", [(1, "distractor"), (4, "distractor"), (2, "static")])
@pytest.mark.parametrize("min_points", [5, 10, 20])
def test_open3d_dbscan_matches_scikit_learn(seed, scenario, min_points):
    with sim.World(seed=seed, scenario=scenario, width=320, height=240) as w:
        frame = points.segment(w.render_depth(), w.intrinsics)
    cloud = frame.points[frame.labels != points.FLOOR]
    ours = points.cluster(cloud, eps=0.05, min_points=min_points)
    theirs = DBSCAN(eps=0.05, min_samples=min_points).fit(cloud).labels_
    assert ours.max() >= 0 and _same_partition(ours, theirs)


def test_min_points_counts_the_point_itself():
    # Ten points within 1 cm, far from anything: a cluster at min_points=10 (itself plus nine),
    # noise at 11 -- scikit-learn's min_samples convention.
    rng = np.random.default_rng(0)
    group = rng.uniform(0, 0.01, (10, 3))
    assert np.all(points.cluster(group, 0.05, 10) == 0)
    assert np.all(points.cluster(group, 0.05, 11) == points.NOISE)
    assert np.all(DBSCAN(eps=0.05, min_samples=11).fit(group).labels_ == -1)


def test_floor_plane_is_mujocos_floor(world):
    frame = points.segment(world.render_depth(), world.intrinsics)
    cid = world.model.camera("q1_camera").id
    # The world's floor z = 0 in the optical frame: normal = up, offset = camera height.
    up = (world.data.cam_xmat[cid].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])).T @ [0, 0, 1]
    assert frame.plane[:3] @ up > math.cos(math.radians(0.2))
    assert frame.plane[3] == pytest.approx(float(world.data.cam_xpos[cid][2]), abs=2e-3)
    again = points.segment(world.render_depth(), world.intrinsics)
    assert np.array_equal(frame.labels, again.labels)  # seeded RANSAC: repeatable
    assert np.count_nonzero(frame.labels == points.FLOOR) > 0.3 * len(frame.labels)


def test_remove_floor_ignores_a_bigger_wall():
    # A wall 1 m ahead with more points than the floor patch: RANSAC alone would pick the wall.
    rng = np.random.default_rng(2)
    wall = np.column_stack((rng.uniform(-1, 1, 3000), rng.uniform(-0.5, 0.06, 3000), np.ones(3000)))
    floor = np.column_stack(
        (rng.uniform(-1, 1, 1000), np.full(1000, 0.068), rng.uniform(0.2, 0.95, 1000))
    )
    both = np.vstack((wall, floor))
    model, _ = points.point_cloud(both).segment_plane(0.01, 3, 50)
    assert abs(model[2]) > 0.99  # plain RANSAC: the wall z = 1
    plane, inliers = points.remove_floor(both)
    assert np.allclose(plane, [0, -1, 0, 0.068], atol=2e-3)
    assert inliers[3000:].all() and inliers[:3000].sum() < 50  # the wall's foot only


def test_fit_sphere_recovers_a_centre_the_mean_misses():
    rng = np.random.default_rng(3)
    centre, radius = np.array([0.1, -0.05, 1.2]), 0.04
    # The visible cap seen from the origin, sampled evenly over its image (like pixels).
    u = rng.uniform(-1, 1, (4000, 2))
    u = u[(u**2).sum(axis=1) < 1] * radius
    surface = centre + np.column_stack((u, -np.sqrt(radius**2 - (u**2).sum(axis=1))))
    for known in (None, radius):
        fitted, r = points.fit_sphere(surface, known)
        assert np.allclose(fitted, centre, atol=1e-9) and r == pytest.approx(radius)
    # The mean sits 2/3 of a radius towards the camera (the mean height of a hemisphere over
    # its disc): the bias the fit removes.
    assert np.linalg.norm(surface.mean(axis=0) - centre) == pytest.approx(2 * radius / 3, rel=0.03)
    noisy = surface + rng.normal(0, 0.002, surface.shape)
    assert np.linalg.norm(points.fit_sphere(noisy, radius)[0] - centre) < 2e-3
    with pytest.raises(ValueError, match="at least 4"):
        points.fit_sphere(surface[:3])


@pytest.mark.parametrize("width, height", [(320, 240), (640, 480)])
def test_find_ball_3d_within_2_cm_up_to_1_5_m(width, height):
    with sim.World(seed=0, width=width, height=height) as w:
        errors = []
        for distance in (0.25, 0.5, 0.8, 1.1, 1.5):
            for bearing in (-0.35, 0.0, 0.35):
                w.place_robot(0.2, -0.1, 0.4)
                w.place_ball(
                    0.2 + distance * math.cos(0.4 + bearing),
                    -0.1 + distance * math.sin(0.4 + bearing),
                )
                ball = points.find_ball_3d(w.render(), w.render_depth(), w.intrinsics)
                errors.append(np.linalg.norm(ball.camera_xyz - _camera_truth(w)))
                assert ball.distance == pytest.approx(w.ball_distance(), abs=0.02)
                pose = w.robot_pose()
                in_world = camera.Transform.planar(pose.x, pose.y, pose.yaw, w.wheel_radius)
                assert np.allclose(in_world.apply(ball.base_xyz), w.ball_position(), atol=0.02)
    assert max(errors) < 0.02
    assert sim.BALL_RADIUS == 0.04  # find_ball_3d's default radius


def test_find_ball_3d_ignores_distractors_and_reports_no_ball(world):
    ball = points.find_ball_3d(world.render(), world.render_depth(), world.intrinsics)
    assert np.linalg.norm(ball.camera_xyz - _camera_truth(world)) < 0.02
    assert np.all(np.linalg.norm(ball.points - ball.camera_xyz, axis=1) < 0.05)
    with sim.World(seed=0, scenario="behind", width=320, height=240) as w:
        assert points.find_ball_3d(w.render(), w.render_depth(), w.intrinsics) is None


def test_find_ball_3d_on_another_pinhole_camera():
    # A synthetic camera (fx != fy, off-centre principal point) looking at a sphere: depth and
    # colour from ray-sphere intersection, floor and sky left out.
    lens = Intrinsics(fx=420.0, fy=400.0, cx=150.0, cy=110.0, width=300, height=200)
    centre, radius = np.array([0.15, 0.05, 1.3]), 0.04
    v, u = np.mgrid[0:200, 0:300]
    rays = np.dstack(((u - lens.cx) / lens.fx, (v - lens.cy) / lens.fy, np.ones((200, 300))))
    a = (rays**2).sum(axis=2)
    b = -2 * rays @ centre
    disc = b**2 - 4 * a * (centre @ centre - radius**2)
    hit = disc >= 0
    depth = np.full((200, 300), np.inf)
    depth[hit] = (-b[hit] - np.sqrt(disc[hit])) / (2 * a[hit])  # z of the nearer intersection
    bgr = np.full((200, 300, 3), 90, np.uint8)
    bgr[hit] = (20, 20, 200)
    no_floor = camera.Transform(np.eye(3), [0.0, 0.0, 10.0])  # nothing near its "floor"
    ball = points.find_ball_3d(bgr, depth, lens, base_from_camera=no_floor)
    assert np.linalg.norm(ball.camera_xyz - centre) < 2e-3


def test_pick_ball_cluster():
    labels = np.array([0, 0, 1, 1, 1, -1, -1, -1, -2, 2])
    red = np.array([1, 0, 1, 1, 0, 1, 1, 1, 1, 1], bool)
    assert points.pick_ball_cluster(labels, red) == 1
    assert points.pick_ball_cluster(labels, red & (labels != 1)) == 0  # tie 0 and 2: lower wins
    assert points.pick_ball_cluster(labels, labels < 0) is None
    with pytest.raises(ValueError, match="same length"):
        points.pick_ball_cluster(labels, red[:3])


def test_downsample_carries_the_red_share():
    cloud = np.array(
        [[0.001, 0.001, 0.001], [0.002, 0.002, 0.002], [0.003, 0.001, 0.001], [0.5, 0.5, 0.5]]
    )
    kept, red = points.downsample(cloud, 0.01, np.array([True, True, False, False]))
    order = np.argsort(kept[:, 0])
    assert np.allclose(kept[order[0]], cloud[:3].mean(axis=0)) and red[order].tolist() == [
        True,
        False,
    ]


def test_bad_input_gets_a_clear_error(world):
    with pytest.raises(ValueError, match="shape"):
        points.cluster(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="eps"):
        points.cluster(np.zeros((4, 3)), eps=0)
    with pytest.raises(ValueError, match="min_points"):
        points.cluster(np.zeros((4, 3)), min_points=0)
    with pytest.raises(ValueError, match="finite"):
        points.point_cloud(np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match="pixel-aligned"):
        points.find_ball_3d(world.render(), np.zeros((10, 10)), world.intrinsics)
    with pytest.raises(TypeError, match="base_from_camera"):
        points.remove_floor(np.zeros((5, 3)), base_from_camera=np.eye(4))


def test_stop_at_distance_keeps_steering():
    from q1course.controller import PController, StopAtDistance
    from q1course.depth_loop import Target3D
    from q1course.vision import Target

    stop = StopAtDistance(PController(), 0.25)
    near = stop(Target3D(x=300.0, y=240.0, area=1.0, distance=0.24, base_xyz=(0.24, 0.0, 0.0)))
    far = stop(Target3D(x=300.0, y=240.0, area=1.0, distance=0.6, base_xyz=(0.6, 0.0, 0.0)))
    assert near.linear_x == 0 and near.angular_z == pytest.approx(0.2)
    assert far.linear_x == 0.2 and far.angular_z == pytest.approx(0.2)
    assert stop(None).linear_x == 0 and stop.image_width == 640
    with pytest.raises(TypeError, match="distance"):
        stop(Target(x=300.0, y=240.0, area=1.0))  # a 2-D target has no distance
    with pytest.raises(ValueError, match="stop_distance"):
        StopAtDistance(stop_distance=0)


def test_depth_detector_and_the_loop_stop_at_a_measured_distance():
    from q1course import depth_loop, loop
    from q1course.controller import StopAtDistance, article_controller

    with sim.World(seed=3, width=320, height=240) as w:
        detector = depth_loop.DepthDetector(w)
        target = detector(w.render())
        assert target.distance == pytest.approx(w.ball_distance(), abs=0.01)
        u, v = camera.project(_camera_truth(w), w.intrinsics)
        assert abs(target.x - u) < 1 and abs(target.y - v) < 1
        controller = StopAtDistance(article_controller(w.intrinsics), 0.25)
        episode = loop.follow(
            w, detector=detector, controller=controller, duration=10.0, camera_hz=15.0
        )
    assert not episode.reached and abs(episode.distance[-1] - 0.25) < 0.03
    assert episode.linear_x[-1] == 0
    # Lesson 4's area rule: pi (fx R / d)^2 with d from the lens, 8.5 cm ahead of the centre.
    fx = w.intrinsics.fx
    assert depth_loop.blob_stop_area(w.intrinsics, 0.25) == pytest.approx(
        math.pi * (fx * 0.04 / 0.165) ** 2
    )
