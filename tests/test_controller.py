"""q1course.controller against the article's rule (SEED.md section 3) and its stated limits."""

import math

import numpy as np
import pytest

from q1course.camera import Q1_CAMERA, Q1_FOVY_DEG, Intrinsics
from q1course.controller import PController, Twist, article_controller
from q1course.vision import Target


def at(x, area=100.0):
    return Target(x=float(x), y=240.0, area=area)


def article_rule(target_x):
    """The article's simple_controller, written out independently: (linear.x, angular.z)."""
    image_center_x = 320
    kp = 0.01
    error = image_center_x - target_x
    angular = kp * error
    if angular > 1.0:
        angular = 1.0
    if angular < -1.0:
        angular = -1.0
    linear = 0.2 if abs(error) < 30 else 0.05
    return linear, angular


@pytest.mark.parametrize(
    "x",
    [
        0,
        100,
        219.5,
        220,
        221,
        289,
        290,
        290.5,
        291,
        319.5,
        320,
        321,
        349,
        350,
        351,
        420,
        421,
        639,
        640,
    ],
)
def test_defaults_are_the_article_rule(x):
    twist = PController()(at(x))
    linear, angular = article_rule(x)
    assert twist.linear_x == linear
    assert twist.angular_z == pytest.approx(angular, abs=1e-12)


def test_signs_follow_ros_convention():
    controller = PController()
    assert controller(at(300)).angular_z > 0  # target left of centre -> turn left (CCW)
    assert controller(at(340)).angular_z < 0
    assert controller(at(320)) == Twist(0.2, 0.0)


def test_center_is_article_half_width_and_can_be_the_optical_axis():
    assert PController().image_center_x == 320
    assert PController(image_width=320).image_center_x == 160  # not the article's hard-coded 320
    exact = PController(image_center_x=319.5)
    assert exact(at(319.5)).angular_z == 0.0
    assert exact(at(309.5)).angular_z == pytest.approx(0.1)


def test_clamp_and_dead_band_with_other_parameters():
    controller = PController(kp=0.05, max_angular=0.4, v_fast=0.3, v_slow=0.1, center_tolerance=5)
    assert controller(at(316)).angular_z == pytest.approx(0.2)
    assert controller(at(316)).linear_x == 0.3  # |error| = 4 < 5
    assert controller(at(315)).linear_x == 0.1  # |error| = 5 is not < 5
    assert controller(at(0)).angular_z == 0.4
    assert controller(at(640)).angular_z == -0.4
    assert controller(None).angular_z == -0.4  # last seen right; default 0.5 rad/s capped at 0.4


def test_speed_limits_hold_for_every_pixel():
    controller = PController(kp=0.2, max_angular=0.7)
    for x in np.linspace(-100, 740, 841):
        twist = controller(at(x))
        assert abs(twist.angular_z) <= 0.7
        assert twist.linear_x in (0.2, 0.05)
    for _ in range(3):
        assert abs(controller(None).angular_z) <= 0.7


def test_lost_target_search_turns_in_place_towards_last_side():
    controller = PController(search_rate=0.3)
    assert controller(None) == Twist(0.0, 0.3)  # never seen: search left
    controller(at(600))  # seen on the right
    assert controller(None) == Twist(0.0, -0.3)
    assert controller(None) == Twist(0.0, -0.3)  # keeps searching that way
    controller(at(10))  # seen on the left
    assert controller(None) == Twist(0.0, 0.3)
    controller(at(600))
    controller.reset()
    assert controller(None) == Twist(0.0, 0.3)
    assert controller.last_error is None


def test_lost_target_stop():
    controller = PController(on_lost="stop")
    controller(at(600))
    assert controller(None) == Twist(0.0, 0.0)


def test_last_error_is_logged():
    controller = PController()
    controller(at(250))
    assert controller.last_error == 70
    controller(None)
    assert controller.last_error is None


def test_stop_area_stops_forward_motion_but_keeps_steering():
    controller = PController(stop_area=5000)
    assert controller(at(300, area=4999)).linear_x == 0.2
    near = controller(at(300, area=5000))
    assert near.linear_x == 0.0 and near.angular_z == pytest.approx(0.2)
    assert PController()(at(300, area=1e9)).linear_x == 0.2  # the article never stops


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"kp": -0.01}, "kp"),
        ({"kp": 0}, "kp"),
        ({"kp": math.nan}, "kp"),
        ({"kp": math.inf}, "kp"),
        ({"image_width": 0}, "image_width"),
        ({"image_width": -640}, "image_width"),
        ({"max_angular": 0}, "max_angular"),
        ({"max_angular": -1}, "max_angular"),
        ({"v_fast": -0.2}, "v_fast"),
        ({"v_slow": math.nan}, "v_slow"),
        ({"center_tolerance": -1}, "center_tolerance"),
        ({"on_lost": "spin"}, "on_lost"),
        ({"search_rate": 0}, "search_rate"),
        ({"search_rate": 2.0}, "search_rate"),
        ({"image_center_x": 700}, "image_center_x"),
        ({"stop_area": 0}, "stop_area"),
    ],
)
def test_bad_parameters_raise_value_error_naming_them(kwargs, word):
    with pytest.raises(ValueError, match=word):
        PController(**kwargs)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"kp": "0.01"}, "kp"),
        ({"image_width": 640.5}, "image_width"),
        ({"image_width": True}, "image_width"),
    ],
)
def test_wrong_types_raise_type_error(kwargs, word):
    with pytest.raises(TypeError, match=word):
        PController(**kwargs)


def test_bad_targets():
    controller = PController()
    with pytest.raises(TypeError, match="target"):
        controller((300, 240))
    with pytest.raises(ValueError, match="target.x"):
        controller(at(math.nan))


# --- the article's controller for another camera ---------------------------------------------
@pytest.mark.parametrize("size", [(640, 480), (320, 240), (320, 480), (800, 480), (160, 120)])
def test_article_controller_keeps_the_article_loop_gain_for_any_camera(size):
    intrinsics = Intrinsics.from_fovy(Q1_FOVY_DEG, *size)
    controller = article_controller(intrinsics)
    # Loop gain K = kp * fx (1/s) and the dead-band in radians are the article's at 640x480.
    assert controller.kp * intrinsics.fx == pytest.approx(0.01 * 529.077063, rel=1e-6)
    assert controller.center_tolerance / intrinsics.fx == pytest.approx(30 / 529.077063, rel=1e-6)
    assert controller.image_width == size[0]


def test_article_controller_at_640x480_is_the_article_default():
    controller = article_controller(Q1_CAMERA, on_lost="stop")
    default = PController(on_lost="stop")
    assert (controller.kp, controller.center_tolerance, controller.image_width) == (
        default.kp,
        default.center_tolerance,
        default.image_width,
    )
