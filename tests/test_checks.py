"""q1course._checks, the one argument-check family: TypeError for a wrong kind of argument,
ValueError for a wrong value, both naming the argument; and the package's stages using it."""

import math

import numpy as np
import pytest

from q1course import _checks, analysis, camera, controller, loop, metrics, sim, vision


@pytest.mark.parametrize(
    "value, expected", [(3, 3.0), (np.float32(0.5), 0.5), (np.int64(-2), -2.0)]
)
def test_real_number_takes_python_and_numpy_numbers(value, expected):
    result = _checks.real_number("x", value)
    assert result == expected and type(result) is float


@pytest.mark.parametrize("value", ["1", None, True, np.bool_(True), [1.0], b"1"])
def test_real_number_refuses_what_is_not_a_number(value):
    with pytest.raises(TypeError, match=r"^x must be a real number, got"):
        _checks.real_number("x", value)


@pytest.mark.parametrize(
    "value, kwargs, message",
    [
        (math.nan, {}, "x must be finite"),
        (math.inf, {}, "x must be finite"),
        (0.0, {"minimum": 0, "strict": True}, "x must be > 0, got 0.0"),
        (-1, {"minimum": 0}, "x must be >= 0, got -1.0"),
        (3.5, {"minimum": 0, "maximum": 3}, "x must be >= 0 and <= 3, got 3.5"),
        (180, {"minimum": 0, "maximum": 180, "strict": True}, "x must be > 0 and < 180, got 180.0"),
    ],
)
def test_real_number_refuses_values_out_of_range(value, kwargs, message):
    with pytest.raises(ValueError, match=message):
        _checks.real_number("x", value, **kwargs)


def test_real_number_bounds_are_inclusive_unless_strict_and_inf_on_request():
    assert _checks.real_number("x", 0, minimum=0) == 0.0
    assert _checks.real_number("x", 3, maximum=3) == 3.0
    assert _checks.real_number("x", math.inf, minimum=0, allow_inf=True) == math.inf


def test_integer():
    assert _checks.integer("n", np.int32(7), minimum=1, maximum=7) == 7
    for wrong in (7.0, "7", True, None):
        with pytest.raises(TypeError, match="n must be an int"):
            _checks.integer("n", wrong)
    with pytest.raises(ValueError, match=r"n must be an int >= 16 and <= 640, got 5000"):
        _checks.integer("n", 5000, minimum=16, maximum=640)


def test_hsv_ranges_takes_valid_boxes_as_ints_and_names_what_is_wrong_in_one():
    boxes = _checks.hsv_ranges("r", [(np.array([0, 0, 0]), [179, 255, 255]), ((5, 5, 5),) * 2])
    assert boxes == (((0, 0, 0), (179, 255, 255)), ((5, 5, 5), (5, 5, 5)))
    assert all(type(v) is int for box in boxes for bound in box for v in bound)
    for wrong, message in [
        (
            [((0, 0, 0), (200, 255, 255))],
            r"r\[0\] upper hue \(degrees / 2 in OpenCV\) must be an "
            r"int >= 0 and <= 179, got 200",
        ),
        ([((0, 0, 0), (9, 9, 9)), ((0, 0, 0), (9, 256, 9))], r"r\[1\] upper saturation .*<= 255"),
        ([((0, 0, -3), (9, 9, 9))], r"r\[0\] lower value must be an int >= 0 .*got -3"),
        ([((0, 50, 0), (9, 40, 9))], r"r\[0\]: lower saturation must be <= upper .*got 50 > 40"),
        ([((0, 0), (9, 9))], r"r\[0\] lower must have 3 values \(H, S, V\), got \(0, 0\)"),
        ([], "r must hold at least one"),
    ]:
        with pytest.raises(ValueError, match=message):
            _checks.hsv_ranges("r", wrong)
    for wrong in ((0, 100, 100), None, [((0, 0, 0), (9.0, 9, 9))]):
        with pytest.raises(TypeError, match=r"^r"):
            _checks.hsv_ranges("r", wrong)


def test_one_of_instance_of_function():
    assert _checks.one_of("mode", "stop", ("search", "stop")) == "stop"
    with pytest.raises(ValueError, match=r"mode must be one of \('search', 'stop'\), got 'spin'"):
        _checks.one_of("mode", "spin", ("search", "stop"))
    with pytest.raises(TypeError, match="w must be a World, got str"):
        _checks.instance_of("w", "world", sim.World, "a World")
    with pytest.raises(TypeError, match="f must be callable"):
        _checks.function("f", 3, "x -> y")


# --- one rule across the package: wrong kind -> TypeError, wrong value -> ValueError -------------
WRONG_KIND = [
    ("World height", lambda: sim.World(height=64.5)),
    ("World seed", lambda: sim.World(seed="three")),
    ("Intrinsics width", lambda: camera.Intrinsics.from_fovy(48.8, 640.0, 480)),
    ("PController image_width", lambda: controller.PController(image_width=640.5)),
    (
        "find_target kernel_size",
        lambda: vision.find_target(np.zeros((8, 8, 3), np.uint8), kernel_size=5.0),
    ),
    (
        "add_sensor_noise sigma",
        lambda: metrics.add_sensor_noise(np.zeros((8, 8, 3), np.uint8), "8"),
    ),
    ("heading_loop pade_order", lambda: analysis.heading_loop(0.01, 529.0, 0.1, 2.5)),
    (
        "simulate_heading distance0",
        lambda: analysis.simulate_heading(controller.PController(), 0.1, distance0="far"),
    ),
    ("wheel_speeds twist", lambda: loop.wheel_speeds((0.1, 0.0), 0.033, 0.15)),
]
WRONG_VALUE = [
    ("World width", lambda: sim.World(width=8)),
    ("Intrinsics fovy_deg", lambda: camera.Intrinsics.from_fovy(180, 640, 480)),
    ("PController on_lost", lambda: controller.PController(on_lost="spin")),
    (
        "find_target kernel_size",
        lambda: vision.find_target(np.zeros((8, 8, 3), np.uint8), kernel_size=4),
    ),
    ("add_sensor_noise sigma", lambda: metrics.add_sensor_noise(np.zeros((8, 8, 3), np.uint8), -1)),
    ("heading_loop pade_order", lambda: analysis.heading_loop(0.01, 529.0, 0.1, 0)),
]


@pytest.mark.parametrize("what, call", WRONG_KIND, ids=[w for w, _ in WRONG_KIND])
def test_a_wrong_kind_of_argument_is_a_type_error_naming_it(what, call):
    with pytest.raises(TypeError, match=what.split()[-1]):
        call()


@pytest.mark.parametrize("what, call", WRONG_VALUE, ids=[w for w, _ in WRONG_VALUE])
def test_a_wrong_value_is_a_value_error_naming_it(what, call):
    with pytest.raises(ValueError, match=what.split()[-1]):
        call()


def test_world_methods_follow_the_rule():
    with sim.World(seed=0, width=32, height=24) as world:
        for call, error, word in [
            (lambda: world.step("1"), TypeError, "duration"),
            (lambda: world.set_lighting("dim"), TypeError, "scale"),
            (lambda: world.render_top(size=64.0), TypeError, "size"),
            (lambda: world.set_wheel_speeds(None, 0), TypeError, "left wheel"),
            (lambda: world.set_wheel_speeds(0, math.inf), ValueError, "right wheel"),
        ]:
            with pytest.raises(error, match=word):
                call()


def test_detection_accepts_none_and_targets_and_names_the_source():
    from q1course.vision import Target

    assert _checks.detection(None) is None
    target = Target(1.0, 2.0, 3.0)
    assert _checks.detection(target) is target
    with pytest.raises(TypeError, match="learned must return a Target"):
        _checks.detection((1, 2), source="learned")
    with pytest.raises(ValueError, match="non-finite pixels"):
        _checks.detection(Target(float("nan"), 2.0, 3.0))
