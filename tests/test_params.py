"""The parameters file (q1course.params): the shipped file says what the code's defaults say, it
has a ROS 2 parameters file's layout, and bad files get errors naming key, value, range and line."""

import inspect

import pytest
import yaml

from q1course import params, vision
from q1course.controller import PController
from q1course.safety import SafetyLayer
from q1course.vision import Target


def _signature_defaults(function):
    return {
        name: p.default
        for name, p in inspect.signature(function).parameters.items()
        if p.default is not inspect.Parameter.empty
    }


# --- the shipped file against the code ---------------------------------------------------------
def test_the_shipped_file_holds_the_codes_defaults():
    shipped = params.load()
    detector = _signature_defaults(vision.find_target)
    assert shipped.color_detector == {
        "lower1": list(vision.RED[0].lower),
        "upper1": list(vision.RED[0].upper),
        "lower2": list(vision.RED[1].lower),
        "upper2": list(vision.RED[1].upper),
        "kernel_size": detector["kernel_size"],
        "min_area": detector["min_area"],
    }
    built = PController()  # None defaults resolved by the controller itself
    expected = {
        name: value for name, value in _signature_defaults(PController).items() if value is not None
    }
    expected.update(
        search_rate=built.search_rate,
        image_center_x=built.image_center_x,
        stop_area=0.0 if built.stop_area is None else built.stop_area,
    )
    assert shipped.simple_controller == expected
    assert shipped.safety_layer == _signature_defaults(SafetyLayer)
    assert shipped.simple_controller == params.defaults().simple_controller


def test_the_shipped_file_has_the_layout_of_a_ros2_parameters_file():
    data = yaml.safe_load(params.DEFAULT_PATH.read_text())
    assert list(data) == ["color_detector", "simple_controller", "safety_layer"]
    for node, section in data.items():
        assert list(section) == ["ros__parameters"]
        for name, value in section["ros__parameters"].items():
            assert name == name.lower() and " " not in name  # snake_case, as nodes declare them
            assert isinstance(value, (int, float, str)) or (
                isinstance(value, list) and all(isinstance(v, int) for v in value)
            )
            # ROS 2 is strict about types: a double must be written as a float, not 30
            if params.SPEC[node][name].type == "double":
                assert isinstance(value, float), f"{node}.{name}"


def test_built_stages_behave_like_the_default_ones():
    shipped = params.load()
    for x in (0.0, 200.0, 305.0, 320.0, 351.0, 639.0):
        target = Target(x=x, y=240.0, area=900.0)
        assert shipped.controller()(target) == PController()(target)
    assert shipped.controller()(None) == PController()(None)
    from q1course.grading import scenes

    bgr = scenes.draw(
        {
            "size": [120, 160],
            "background": [110, 110, 110],
            "shapes": [{"circle": [40, 60, 18], "bgr": [30, 30, 220]}],
        }
    )
    assert shipped.detector()(bgr) == vision.find_target(bgr)
    layer = shipped.safety()
    assert (layer.max_linear, layer.timeout) == (0.2, 0.5)


# --- bad files ---------------------------------------------------------------------------------
def _file(node, body):
    return f"{node}:\n  ros__parameters:\n    v_slow: 0.05\n{body}"


@pytest.mark.parametrize(
    "node, body, key, words",
    [
        ("simple_controller", "    kq: 0.02\n", "simple_controller.kq", ["unknown", "kp"]),
        ("simple_controller", "    kp: 5.0\n", "simple_controller.kp", ["5.0", "(0, 1]", "rad/s"]),
        ("simple_controller", "    kp: -0.01\n", "simple_controller.kp", ["-0.01", "(0, 1]"]),
        (
            "simple_controller",
            "    kp: fast\n",
            "simple_controller.kp",
            ["'fast'", "str", "double"],
        ),
        (
            "simple_controller",
            "    center_tolerance: 30\n",
            "simple_controller.center_tolerance",
            ["30", "integer", "30.0", "[0, 4096]"],
        ),
        (
            "simple_controller",
            "    image_width: 640.0\n",
            "simple_controller.image_width",
            ["640.0", "not an integer", "[16, 4096]"],
        ),
        (
            "simple_controller",
            "    on_lost: spin\n",
            "simple_controller.on_lost",
            ["'spin'", "'search'", "'stop'"],
        ),
        ("safety_layer", "    timeout: .nan\n", "safety_layer.timeout", ["nan", "(0, 10] s"]),
        ("safety_layer", "    max_linear: 0.0\n", "safety_layer.max_linear", ["0.0", "(0, 1] m/s"]),
        (
            "color_detector",
            "    lower1: [0, 300, 100]\n",
            "color_detector.lower1",
            ["300", "[0, 255]"],
        ),
        ("color_detector", "    upper2: [179, 255]\n", "color_detector.upper2", ["3 integers"]),
        (
            "color_detector",
            "    upper2: [200, 255, 255]\n",  # hue in degrees: OpenCV's 8-bit hue is 0..179
            "color_detector.upper2",
            ["200", "out of range", "hue 0..179"],
        ),
        (
            "color_detector",
            "    lower1: [20, 100, 100]\n",  # above upper1's hue 10: the range matches nothing
            "color_detector.lower1",
            ["[20, 100, 100]", "lies above upper1 = [10, 255, 255]", "matches nothing"],
        ),
        ("color_detector", "    kernel_size: 4\n", "color_detector.kernel_size", ["4", "odd"]),
    ],
)
def test_a_bad_value_is_named_with_its_value_range_and_line(node, body, key, words):
    first = {"color_detector": "kernel_size: 5", "safety_layer": "timeout: 0.5"}
    text = _file(node, body).replace("v_slow: 0.05", first.get(node, "v_slow: 0.05"))
    with pytest.raises(params.ParameterError) as caught:
        params.loads(text, source="mine.yaml")
    message = str(caught.value)
    assert caught.value.key == key and caught.value.line == 4
    assert message.startswith("mine.yaml, line 4: ") and key in message
    for word in words:
        assert word in message, (word, message)


def test_an_unknown_node_or_layout_is_named():
    with pytest.raises(params.ParameterError, match=r"line 2: unknown node 'colour_detector'"):
        params.loads("# comment\ncolour_detector:\n  ros__parameters:\n    kernel_size: 5\n")
    with pytest.raises(params.ParameterError, match="exactly one key, ros__parameters"):
        params.loads("color_detector:\n  kernel_size: 5\n")
    with pytest.raises(params.ParameterError, match="line 4: not valid YAML"):
        params.loads("simple_controller:\n  ros__parameters:\n    kp: [0.01\n    v_fast: 0.2\n")


def test_cross_checks_between_parameters():
    with pytest.raises(params.ParameterError, match=r"image_center_x = 400.0 .*image_width = 320"):
        params.loads(
            _file("simple_controller", "    image_width: 320\n    image_center_x: 400.0\n")
        )
    with pytest.raises(params.ParameterError, match=r"search_rate = 0.8 .*max_angular = 0.5"):
        params.loads(_file("simple_controller", "    max_angular: 0.5\n    search_rate: 0.8\n"))


def test_missing_keys_keep_their_defaults_and_replace_validates():
    only_kp = params.loads("simple_controller:\n  ros__parameters:\n    kp: 0.02\n")
    assert only_kp.simple_controller["kp"] == 0.02
    assert only_kp.safety_layer == params.defaults().safety_layer
    small = params.load().replace(
        "simple_controller", kp=0.02, image_width=320, image_center_x=160.0, center_tolerance=15.0
    )
    assert small.controller().image_width == 320 and small.simple_controller["v_fast"] == 0.2
    with pytest.raises(params.ParameterError, match=r"safety_layer.timeout = -1.0"):
        small.replace("safety_layer", timeout=-1.0)
    again = params.loads(small.to_yaml())
    assert again.simple_controller == small.simple_controller


def test_stop_area_zero_means_never_and_a_missing_file_is_named(tmp_path):
    assert params.load().controller().stop_area is None
    near = params.defaults().replace("simple_controller", stop_area=2000.0).controller()
    assert near.stop_area == 2000.0 and near(Target(320.0, 240.0, 2500.0)).linear_x == 0.0
    with pytest.raises(FileNotFoundError, match="nothere.yaml"):
        params.load(tmp_path / "nothere.yaml")
