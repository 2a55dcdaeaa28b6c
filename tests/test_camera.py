"""q1course.camera against closed forms and against MuJoCo's own rendering of the ball."""

import math

import numpy as np
import pytest

from q1course import camera, sim, vision
from q1course.camera import Q1_CAMERA, Intrinsics, bearing, pixel_of_bearing


# --- closed-form intrinsics -----------------------------------------------------------------------
def test_q1_camera_focal_length_is_the_closed_form():
    # fx = (H / 2) / tan(fovy / 2): the image's half-height seen under half the vertical field
    # of view.
    expected = 240 / math.tan(math.radians(48.8) / 2)
    assert expected == pytest.approx(529.077, abs=1e-3)
    assert Q1_CAMERA.fx == pytest.approx(expected, rel=1e-12)
    assert Q1_CAMERA.fy == Q1_CAMERA.fx  # square pixels
    assert (Q1_CAMERA.cx, Q1_CAMERA.cy) == (319.5, 239.5)  # pixel centres at whole numbers
    assert (Q1_CAMERA.width, Q1_CAMERA.height) == (640, 480)


def test_ninety_degree_camera_has_focal_length_half_its_height():
    intrinsics = Intrinsics.from_fovy(90, 480, 480)
    assert intrinsics.fx == pytest.approx(240)  # tan(45 deg) = 1
    assert intrinsics.hfov == pytest.approx(math.pi / 2) and intrinsics.vfov == pytest.approx(
        math.pi / 2
    )


def test_fields_of_view():
    assert math.degrees(Q1_CAMERA.vfov) == pytest.approx(48.8)
    # A 4:3 image: tan(hfov / 2) = (4 / 3) tan(vfov / 2).
    assert math.tan(Q1_CAMERA.hfov / 2) == pytest.approx(4 / 3 * math.tan(math.radians(24.4)))
    assert math.degrees(Q1_CAMERA.hfov) == pytest.approx(62.4, abs=0.1)


def test_scaled_keeps_the_lens_and_halves_the_pixels():
    half = Q1_CAMERA.scaled(320, 240)
    assert half.fx == pytest.approx(Q1_CAMERA.fx / 2)
    assert (half.cx, half.cy) == (159.5, 119.5)
    assert half.vfov == pytest.approx(Q1_CAMERA.vfov) and half.hfov == pytest.approx(Q1_CAMERA.hfov)


# --- bearing -----------------------------------------------------------------------------------
def test_bearing_is_zero_on_the_axis_and_positive_to_the_left():
    assert bearing(Q1_CAMERA.cx) == 0.0
    assert bearing(100.0) > 0 > bearing(500.0)  # left of centre is positive (ROS yaw convention)
    assert bearing(319.5 - 50) == pytest.approx(-bearing(319.5 + 50))


def test_bearing_values():
    assert bearing(0.0) == pytest.approx(math.atan(319.5 / Q1_CAMERA.fx))
    # The outer edges of the outermost pixels (x = -0.5 and 639.5) are half the horizontal FOV.
    assert bearing(-0.5) == pytest.approx(Q1_CAMERA.hfov / 2)
    assert bearing(639.5) == pytest.approx(-Q1_CAMERA.hfov / 2)
    # A point 1 m ahead and 0.1 m to the left projects at cx - fx * 0.1 / 1.
    assert bearing(319.5 - Q1_CAMERA.fx * 0.1) == pytest.approx(math.atan2(0.1, 1.0))
    # The article's image_center_x = 320 is half a pixel right of the axis.
    assert bearing(320) == pytest.approx(-0.5 / Q1_CAMERA.fx, rel=1e-6)


def test_bearing_of_arrays_and_the_inverse():
    columns = np.linspace(-0.5, 639.5, 33)
    angles = bearing(columns)
    assert isinstance(angles, np.ndarray) and angles.shape == columns.shape
    assert np.all(np.diff(angles) < 0)  # further right, further clockwise
    np.testing.assert_allclose(pixel_of_bearing(angles), columns, atol=1e-9)
    assert isinstance(bearing(np.float32(10)), float) and isinstance(pixel_of_bearing(0.1), float)
    assert pixel_of_bearing(0.0) == 319.5


def test_bearing_depends_on_the_resolution_through_the_intrinsics():
    # The same direction lands on half the column number at half the width.
    half = Q1_CAMERA.scaled(320, 240)
    assert bearing(100.0, half) == pytest.approx(bearing(200.5, Q1_CAMERA))


# --- bad input ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "fovy, width, height, name",
    [
        (0, 640, 480, "fovy_deg"),
        (180, 640, 480, "fovy_deg"),
        (-10, 640, 480, "fovy_deg"),
        (float("nan"), 640, 480, "fovy_deg"),
        (48.8, 0, 480, "width"),
        (48.8, 640, -1, "height"),
    ],
)
def test_bad_intrinsics_values_are_named(fovy, width, height, name):
    with pytest.raises(ValueError, match=name):
        Intrinsics.from_fovy(fovy, width, height)


@pytest.mark.parametrize(
    "fovy, width, height, name",
    [
        ("48.8", 640, 480, "fovy_deg"),
        (True, 640, 480, "fovy_deg"),
        (48.8, 640.0, 480, "width"),
        (48.8, 640, None, "height"),
    ],
)
def test_intrinsics_arguments_of_the_wrong_type_are_named(fovy, width, height, name):
    with pytest.raises(TypeError, match=name):
        Intrinsics.from_fovy(fovy, width, height)


def test_bad_bearing_arguments_are_named():
    with pytest.raises(TypeError, match="intrinsics"):
        bearing(10.0, intrinsics=(529.0, 319.5))
    with pytest.raises(TypeError, match="^x must"):
        bearing(None)
    with pytest.raises(TypeError, match="^x must"):
        bearing("left")
    with pytest.raises(TypeError, match="angle"):
        pixel_of_bearing(None)
    with pytest.raises(ValueError, match="angle"):
        pixel_of_bearing(math.pi / 2)  # beside the camera: no pixel


# --- the simulator's camera -----------------------------------------------------------------------
def test_world_camera_is_the_q1_camera():
    with sim.World(seed=0) as world:
        assert world.intrinsics == Q1_CAMERA
        assert float(world.model.cam_fovy[world.model.camera("q1_camera").id]) == camera.Q1_FOVY_DEG


def _ball_sweep(width, height, distances=(0.8, 1.5, 3.0)):
    """(world, true bearing, distance) with the ball at angles across the view, fully in frame."""
    with sim.World(seed=0, width=width, height=height) as world:
        world.place_robot(-1.2, -0.3, 0.15)
        camera_id = world.model.camera("q1_camera").id
        eye = world.data.cam_xpos[camera_id].copy()
        yaw = world.robot_pose().yaw
        half_view = world.intrinsics.hfov / 2
        for distance in distances:
            margin = math.asin(sim.BALL_RADIUS / distance) + math.radians(1)
            for fraction in np.linspace(-1, 1, 7):
                angle = yaw + fraction * (half_view - margin)
                world.place_ball(
                    eye[0] + distance * math.cos(angle), eye[1] + distance * math.sin(angle)
                )
                yield world, world.ball_bearing(), distance


@pytest.mark.parametrize("width, height", [(640, 480), (320, 240)])
def test_ball_pixels_sit_where_the_pinhole_model_puts_them(width, height):
    """The ball's visible pixels (MuJoCo's segmentation) against the intrinsics.

    A sphere at bearing b whose angular radius is a (sin a = r / distance) looks like an ellipse
    whose left and right edges are the columns of bearings b + a and b - a; its pixel centroid is
    the ellipse's centre, midway between them (slightly outside the column of b itself: ~0.8 px at
    0.8 m and 27 degrees). Measured residuals are below 0.1 px; 0.25 px allows for rasterisation.
    """
    checked = 0
    for world, true_bearing, _ in _ball_sweep(width, height):
        rows, cols = np.nonzero(world.ball_mask())
        assert cols.size > 0 and cols.min() > 0 and cols.max() < width - 1  # whole ball in frame
        cid = world.model.camera("q1_camera").id
        offset = world.ball_position() - world.data.cam_xpos[cid]
        a = math.asin(sim.BALL_RADIUS / np.linalg.norm(offset))
        edges = pixel_of_bearing([true_bearing + a, true_bearing - a], world.intrinsics)
        assert cols.mean() == pytest.approx(edges.mean(), abs=0.25)
        # So the centroid's own bearing is off by that outward shift only: under 1 px here.
        assert bearing(cols.mean(), world.intrinsics) == pytest.approx(
            true_bearing, abs=1 / world.intrinsics.fx
        )
        checked += 1
    assert checked == 21


@pytest.mark.parametrize("width, height", [(640, 480), (320, 240)])
def test_detected_ball_bearing_is_the_true_angle(width, height):
    """find_target -> bearing against the simulator's true angle of the ball centre.

    The detector sees only the lit part of the ball (its shaded side falls below V = 100), which
    moves the centroid sideways by up to ~3 px at 640 x 480 from 1 m on (measured), i.e. ~0.35
    degrees; allow 0.5 degrees: what a proportional controller on bearing has to live with.
    """
    for world, true_bearing, distance in _ball_sweep(width, height, distances=(1.0, 2.0)):
        target = vision.find_target(world.render())
        assert target is not None, (
            f"ball not found at {math.degrees(true_bearing):.1f} deg, {distance} m"
        )
        assert bearing(target.x, world.intrinsics) == pytest.approx(
            true_bearing, abs=math.radians(0.5)
        )
