"""World.render_depth and camera.backproject against MuJoCo's ground truth and closed forms."""

import math

import mujoco
import numpy as np
import pytest

from q1course import camera, sim, vision
from q1course.camera import Intrinsics, Transform


@pytest.fixture(scope="module")
def world():
    with sim.World(seed=3, width=320, height=240) as w:
        yield w


def _world_from_optical(w):
    """MuJoCo's own camera pose (its frame: x right, y up, z backwards) as world <- optical."""
    cid = w.model.camera("q1_camera").id
    rotation = w.data.cam_xmat[cid].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    return Transform(rotation, w.data.cam_xpos[cid].copy())


def _segmentation(w):
    renderer = w._renderer(w.height, w.width)
    renderer.enable_segmentation_rendering()
    try:
        renderer.update_scene(w.data, camera="q1_camera")
        ids = renderer.render()
    finally:
        renderer.disable_segmentation_rendering()
    return ids[:, :, 0], ids[:, :, 1]


def _geom_pixels(w, name):
    ids, types = _segmentation(w)
    return (ids == w.model.geom(name).id) & (types == int(mujoco.mjtObj.mjOBJ_GEOM))


def test_depth_image_is_aligned_float_metres(world):
    depth = world.render_depth()
    assert depth.shape == world.render().shape[:2] and depth.dtype == np.float32
    assert np.array_equal(depth, world.render_depth())  # no noise by default: exact and repeatable


def test_floor_pixels_land_on_the_floor(world):
    floor = _geom_pixels(world, "floor")
    points = camera.backproject(world.render_depth(max_range=math.inf), world.intrinsics, floor)
    assert len(points) > 10_000
    heights = _world_from_optical(world).apply(points)[:, 2]
    assert np.abs(heights).max() < 1e-3  # metres above the floor plane z = 0


def test_depth_is_planar_not_along_the_ray(world):
    # Bottom row of the image: the floor at camera height h is at depth h * fy / (v - cy).
    h = float(world.data.cam_xpos[world.model.camera("q1_camera").id][2])
    lens = world.intrinsics
    depth = world.render_depth()
    v = lens.height - 1
    assert depth[v, lens.width // 2] == pytest.approx(h * lens.fy / (v - lens.cy), rel=1e-4)
    # The same row's corner pixel has the same planar depth, though its ray is longer.
    assert depth[v, 0] == pytest.approx(depth[v, lens.width // 2], rel=1e-4)


def test_ball_pixels_lie_on_the_ball(world):
    world.place_robot(0.0, 0.0, 0.0)
    world.place_ball(0.8, 0.1)
    mask = world.ball_mask()
    points = camera.backproject(world.render_depth(), world.intrinsics, mask)
    assert len(points) == np.count_nonzero(mask) > 100
    red = vision.hsv_mask(world.render()) > 0  # the colour image's red pixels: all on the ball
    assert red.sum() > 0.5 * np.count_nonzero(mask) and not np.any(red & (mask == 0))
    radii = np.linalg.norm(_world_from_optical(world).apply(points) - world.ball_position(), axis=1)
    # MuJoCo draws the sphere as facets, just inside the true surface.
    assert np.abs(radii - sim.BALL_RADIUS).max() < 1.5e-3


def test_q1_camera_transform_matches_the_model(world):
    world.place_robot(0.3, -0.2, 0.7)
    body = world.model.body("q1").id
    world_from_base = Transform(world.data.xmat[body].reshape(3, 3), world.data.xpos[body].copy())
    composed = world_from_base @ camera.Q1_BASE_FROM_CAMERA
    truth = _world_from_optical(world)
    assert np.allclose(composed.rotation, truth.rotation, atol=1e-9)
    assert np.allclose(composed.translation, truth.translation, atol=1e-9)
    assert camera.Q1_BASE_FROM_LINK.translation[2] + world.wheel_radius == pytest.approx(
        float(truth.translation[2])
    )
    pose = world.robot_pose()
    planar = Transform.planar(pose.x, pose.y, pose.yaw, world.wheel_radius)
    assert np.allclose(planar.rotation, world_from_base.rotation, atol=1e-6)


def test_noise_grows_with_depth_squared_and_is_seeded(world):
    world.reset()
    floor = _geom_pixels(world, "floor")
    exact = world.render_depth()
    noisy = world.render_depth(noise=0.01, seed=5)
    assert np.array_equal(noisy, world.render_depth(noise=0.01, seed=5))
    assert not np.array_equal(noisy, world.render_depth(noise=0.01, seed=6))
    keep = floor & np.isfinite(exact) & np.isfinite(noisy)
    scaled = (noisy[keep] - exact[keep]) / exact[keep] ** 2
    assert np.std(scaled) == pytest.approx(0.01, rel=0.05)
    assert abs(np.mean(scaled)) < 5e-4


def test_default_seed_follows_the_clock(world):
    world.reset()
    first = world.render_depth(noise=0.01)
    assert np.array_equal(first, world.render_depth(noise=0.01))
    world.step(0.1)
    assert not np.array_equal(first, world.render_depth(noise=0.01))


def test_dropout_and_range(world):
    world.reset()
    depth = world.render_depth(dropout=0.2, seed=1)
    assert np.isnan(depth).mean() == pytest.approx(0.2, abs=0.01)
    clipped = world.render_depth(min_range=0.3, max_range=2.0)
    exact = world.render_depth(max_range=math.inf)
    assert np.all(np.isneginf(clipped[exact < 0.3]))
    assert np.all(np.isposinf(clipped[exact > 2.0]))
    inside = (exact >= 0.3) & (exact <= 2.0)
    assert np.array_equal(clipped[inside], exact[inside])
    assert np.isposinf(world.render_depth()[0]).all()  # the top row sees the sky


@pytest.mark.parametrize(
    "kwargs, error",
    [
        ({"noise": -0.1}, ValueError),
        ({"dropout": 1.0}, ValueError),
        ({"noise": "x"}, TypeError),
        ({"max_range": 1.0, "min_range": 2.0}, ValueError),
        ({"seed": 1.5}, TypeError),
    ],
)
def test_render_depth_rejects_bad_arguments(world, kwargs, error):
    with pytest.raises(error, match=next(iter(kwargs))):
        world.render_depth(**kwargs)


def test_backproject_closed_form_and_project_inverts_it():
    lens = Intrinsics(fx=300.0, fy=280.0, cx=40.0, cy=30.5, width=80, height=60)
    depth = np.full((60, 80), 2.0)
    depth[0, 0], depth[1, 1], depth[2, 2], depth[3, 3] = np.nan, np.inf, -np.inf, 0.0
    points = camera.backproject(depth, lens)
    assert points.shape == (80 * 60 - 4, 3)
    # Pixel (u=10, v=5): row 5, column 10, after the four invalid pixels before it.
    index = 5 * 80 + 10 - 4
    assert np.allclose(points[index], [(10 - 40.0) * 2 / 300, (5 - 30.5) * 2 / 280, 2.0])
    rows, cols = np.nonzero(np.isfinite(depth) & (depth > 0))
    assert np.allclose(camera.project(points, lens), np.column_stack((cols, rows)))
    mask = np.zeros((60, 80), np.uint8)
    mask[10:12, 20:23] = 255
    x = camera.backproject(depth, lens, mask)[:, 0]
    assert np.allclose(x, np.tile((np.arange(20, 23) - 40) / 150, 2))


def test_backproject_rejects_bad_input():
    lens = camera.Q1_CAMERA.scaled(80, 60)
    with pytest.raises(TypeError, match="depth"):
        camera.backproject(np.zeros((60, 80), np.uint16), lens)
    with pytest.raises(ValueError, match=r"\(60, 80\)"):
        camera.backproject(np.zeros((80, 60)), lens)
    with pytest.raises(ValueError, match="mask"):
        camera.backproject(np.ones((60, 80)), lens, np.ones((10, 10), bool))
    with pytest.raises(TypeError, match="intrinsics"):
        camera.backproject(np.ones((60, 80)), (500, 500))
    with pytest.raises(ValueError, match="in front"):
        camera.project([0.0, 0.0, -1.0], lens)


def test_transform_algebra():
    a = Transform.planar(1.0, 2.0, 0.5, 0.1)
    b = camera.Q1_BASE_FROM_CAMERA
    p = np.array([[0.1, -0.2, 1.5], [0.0, 0.0, 0.3]])
    assert np.allclose((a @ b).apply(p), a.apply(b.apply(p)))
    assert np.allclose(b.inverse().apply(b.apply(p)), p)
    assert np.allclose(camera.LINK_FROM_OPTICAL.apply([0.0, 0.0, 1.0]), [1.0, 0.0, 0.0])  # forward
    assert np.allclose(camera.LINK_FROM_OPTICAL.apply([1.0, 0.0, 0.0]), [0.0, -1.0, 0.0])  # right
    assert np.allclose(camera.LINK_FROM_OPTICAL.apply([0.0, 1.0, 0.0]), [0.0, 0.0, -1.0])  # down
    with pytest.raises(ValueError, match="rotation"):
        Transform(np.diag([1.0, 1.0, -1.0]), np.zeros(3))
    with pytest.raises(ValueError, match="translation"):
        Transform(np.eye(3), np.zeros(2))
