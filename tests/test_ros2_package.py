"""The generated ROS 2 package q1_color_follower, and its nodes' logic.

ROS 2 is not installed here, so nothing in this file runs a node, colcon or ros2 launch, and no
rclpy stand-in is used. What is tested: (1) the generated files structurally — package.xml
against the package format 3 rules (REP 149) and against what the code imports, setup.py's
``setup()`` arguments (captured by running setup.py with setuptools' ``setup`` replaced by a
recorder), setup.cfg, the launch file and node files through their syntax trees, the parameters
file against what the nodes declare; (2) the nodes' logic, ``q1course.ros2_nodes``, as plain
Python against closed forms and the article's rules.
"""

import ast
import configparser
import re
import runpy
import sys
import types
from array import array
from xml.etree import ElementTree

import pytest
import yaml

from q1course import images, params, ros2_nodes, vision
from q1course.ros2_package import PACKAGE, main, write_package


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    return write_package(tmp_path_factory.mktemp("ws") / "q1_ws")


def _tree(path):
    return ast.parse(path.read_text(), filename=str(path))


def _calls(tree, name):
    """Every call in ``tree`` of a function or method called ``name``."""
    return [
        node
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and (getattr(node.func, "id", None) == name or getattr(node.func, "attr", None) == name)
    ]


def _keywords(call):
    return {k.arg: k.value for k in call.keywords}


# --- the files -------------------------------------------------------------------------------
def test_the_package_has_the_articles_files(package):
    files = sorted(str(p.relative_to(package)) for p in package.rglob("*") if p.is_file())
    assert files == [
        "README.md",
        "config/q1_follower.yaml",
        "launch/color_follower.launch.py",
        "package.xml",
        "q1_color_follower/__init__.py",
        "q1_color_follower/color_detector.py",
        "q1_color_follower/simple_controller.py",
        "resource/q1_color_follower",
        "setup.cfg",
        "setup.py",
    ]
    assert package == package.parent.parent / "src" / PACKAGE
    assert (package / "resource" / PACKAGE).read_bytes() == b""  # the ament index marker
    for path in package.rglob("*.py"):
        compile(path.read_text(), str(path), "exec")  # every Python file compiles
    # The parameters file is lesson 8's, byte for byte.
    assert (package / "config" / "q1_follower.yaml").read_bytes() == (
        params.DEFAULT_PATH.read_bytes()
    )


_DEPENDENCY_TAGS = {
    "build_depend",
    "build_export_depend",
    "buildtool_depend",
    "buildtool_export_depend",
    "exec_depend",
    "depend",
    "doc_depend",
    "test_depend",
    "conflict",
    "replace",
    "group_depend",
    "member_of_group",
}
_HEAD = ["name", "version", "description", "maintainer", "license"]


def test_package_xml_follows_format_3(package):
    root = ElementTree.parse(package / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    tags = [child.tag for child in root]
    # REP 149: name, version, description, then maintainers and licenses (at least one each),
    # then urls and authors, dependencies, and export last.
    head = [t for t in tags if t in _HEAD]
    assert head[:3] == ["name", "version", "description"] and tags[:3] == head[:3]
    assert tags.count("name") == tags.count("version") == tags.count("description") == 1
    assert "maintainer" in tags and "license" in tags
    assert max(tags.index(t) for t in tags if t in _HEAD) < min(
        tags.index(t) for t in tags if t in _DEPENDENCY_TAGS
    )
    assert tags[-1] == "export"
    assert set(tags) <= set(_HEAD) | {"url", "author", "export"} | _DEPENDENCY_TAGS
    name = root.findtext("name")
    assert name == PACKAGE and re.fullmatch(r"[a-z][a-z0-9_]*", name)
    assert re.fullmatch(r"\d+\.\d+\.\d+", root.findtext("version"))
    for maintainer in root.findall("maintainer"):
        assert re.fullmatch(r"[^@\s]+@[^@\s]+\.[a-z]+", maintainer.get("email"))
        assert maintainer.text.strip()
    assert root.findtext("license") == "Apache-2.0"
    assert root.find("export").findtext("build_type") == "ament_python"
    assert [e.text for e in root.findall("buildtool_depend")] == ["ament_python"]
    runtime = [e.text for e in root if e.tag in ("depend", "exec_depend")]
    assert len(runtime) == len(set(runtime))
    assert {"rclpy", "cv_bridge", "sensor_msgs", "geometry_msgs", "launch", "launch_ros"} <= set(
        runtime
    )


# What each imported top-level module is called as a ROS dependency (rosdep key).
_ROSDEP = {"yaml": "python3-yaml", "numpy": "python3-numpy", "cv2": "python3-opencv"}
_STDLIB = {"os", "glob", "math"}


def test_package_xml_declares_every_ros_package_the_code_imports(package):
    root = ElementTree.parse(package / "package.xml").getroot()
    runtime = {e.text for e in root if e.tag in ("depend", "exec_depend")}
    imported = set()
    for path in [*package.glob("q1_color_follower/*.py"), *package.glob("launch/*.py")]:
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                imported.add(node.module.split(".")[0])
    assert "q1course" in imported  # a pip package, installed as the README says
    needed = {_ROSDEP.get(m, m) for m in imported - _STDLIB - {"q1course"}}
    assert needed <= runtime, needed - runtime
    # q1course.vision needs numpy and OpenCV at run time: from ROS's packages.
    assert {"python3-numpy", "python3-opencv", "python3-yaml"} <= runtime


@pytest.fixture(scope="module")
def setup_kwargs(package):
    """setup.py's ``setup()`` arguments: run in its folder with ``setup`` recording them."""
    recorded = {}
    recorder = types.ModuleType("setuptools")
    recorder.setup = lambda **kwargs: recorded.update(kwargs)
    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(sys.modules, "setuptools", recorder)
        patch.chdir(package)
        runpy.run_path(str(package / "setup.py"), run_name="__main__")
    return recorded


def test_setup_py_declares_the_articles_data_files_and_entry_points(package, setup_kwargs):
    kw = setup_kwargs
    root = ElementTree.parse(package / "package.xml").getroot()
    assert (kw["name"], kw["version"], kw["license"]) == (
        PACKAGE,
        root.findtext("version"),
        "Apache-2.0",
    )
    assert kw["packages"] == [PACKAGE]
    data = dict(kw["data_files"])
    assert data["share/ament_index/resource_index/packages"] == [f"resource/{PACKAGE}"]
    assert data[f"share/{PACKAGE}"] == ["package.xml"]
    assert data[f"share/{PACKAGE}/launch"] == ["launch/color_follower.launch.py"]
    assert data[f"share/{PACKAGE}/config"] == ["config/q1_follower.yaml"]
    for files in data.values():
        assert all((package / f).is_file() for f in files)
    scripts = dict(
        line.replace(" ", "").split("=") for line in kw["entry_points"]["console_scripts"]
    )
    assert scripts == {
        "color_detector": f"{PACKAGE}.color_detector:main",
        "simple_controller": f"{PACKAGE}.simple_controller:main",
    }
    for target in scripts.values():  # each entry point names a top-level function main(args)
        module, function = target.split(":")
        tree = _tree(package / (module.replace(".", "/") + ".py"))
        (main_def,) = [
            n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == function
        ]
        assert [a.arg for a in main_def.args.args] == ["args"]


def test_setup_cfg_installs_the_scripts_where_ros2_run_looks(package):
    config = configparser.ConfigParser()
    config.read(package / "setup.cfg")
    assert config["develop"]["script_dir"] == f"$base/lib/{PACKAGE}"
    assert config["install"]["install_scripts"] == f"$base/lib/{PACKAGE}"


def test_launch_file_starts_both_nodes_with_the_parameters_file(package, setup_kwargs):
    tree = _tree(package / "launch" / "color_follower.launch.py")
    assert any(
        isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
        for n in tree.body
    )
    (share,) = _calls(tree, "get_package_share_directory")
    assert ast.literal_eval(share.args[0]) == PACKAGE
    (join,) = [c for c in _calls(tree, "join") if share in c.args]
    assert [ast.literal_eval(a) for a in join.args[1:]] == ["config", "q1_follower.yaml"]
    nodes = _calls(tree, "Node")
    assert len(nodes) == 2
    scripts = {
        line.split("=")[0].strip() for line in setup_kwargs["entry_points"]["console_scripts"]
    }
    started = set()
    for node in nodes:
        kw = _keywords(node)
        values = {k: ast.literal_eval(kw[k]) for k in ("package", "executable", "name", "output")}
        assert values["package"] == PACKAGE and values["output"] == "screen"
        assert values["executable"] == values["name"]
        started.add(values["name"])
        passed = [getattr(e, "id", None) for e in kw["parameters"].elts]
        assert passed[0] == "config"  # the parameters file, first
    assert started == scripts
    # The safety section goes to simple_controller under the prefix its node declares.
    prefixes = [
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and n.value == ros2_nodes.SAFETY_PREFIX
    ]
    assert prefixes == [ros2_nodes.SAFETY_PREFIX]
    names = [ast.literal_eval(c.args[0]) for c in _calls(tree, "DeclareLaunchArgument")]
    assert names == ["use_sim_time"]


def _node_facts(path):
    tree = _tree(path)
    init = [c for c in _calls(tree, "__init__") if isinstance(c.func.value, ast.Call)]
    declared = [ast.literal_eval(c.args[0]) for c in _calls(tree, "declared_parameters")]
    subscriptions = [
        (c.args[0].id, ast.literal_eval(c.args[1]), ast.literal_eval(c.args[3]))
        for c in _calls(tree, "create_subscription")
    ]
    publishers = [
        (c.args[0].id, ast.literal_eval(c.args[1]), ast.literal_eval(c.args[2]))
        for c in _calls(tree, "create_publisher")
    ]
    imported = {
        (n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names
    }
    return ast.literal_eval(init[0].args[0]), declared, subscriptions, publishers, imported


def test_nodes_have_the_articles_names_topics_and_queues(package):
    name, declared, subs, pubs, imported = _node_facts(package / PACKAGE / "color_detector.py")
    assert (name, declared) == ("color_detector", ["color_detector"])
    assert subs == [("Image", "/camera/image_raw", 10)]
    assert pubs[0] == ("PointStamped", "/target_position", 10)
    name, declared, subs, pubs, imported2 = _node_facts(package / PACKAGE / "simple_controller.py")
    assert (name, declared) == ("simple_controller", ["simple_controller"])
    assert subs[0] == ("PointStamped", "/target_position", 10)
    assert pubs == [("Twist", "/cmd_vel", 10)]
    # Every q1course name the nodes import exists in the package the robot installs.
    for module, attribute in imported | imported2:
        if module.startswith("q1course"):
            assert hasattr(__import__(module, fromlist=[attribute]), attribute), attribute


def test_nodes_call_only_what_the_cores_have(package):
    for path, core in (
        (package / PACKAGE / "color_detector.py", ros2_nodes.ColorDetectorCore),
        (package / PACKAGE / "simple_controller.py", ros2_nodes.SimpleControllerCore),
    ):
        tree = _tree(path)
        used = {
            n.attr
            for n in ast.walk(tree)
            if isinstance(n, ast.Attribute)
            and isinstance(n.value, ast.Attribute)
            and n.value.attr == "core"
        }
        assert used and all(hasattr(core(), name) for name in used), used
    tree = _tree(package / PACKAGE / "color_detector.py")
    stamped = [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Assign) and ast.unparse(n.targets[0]) == "point.header.stamp"
    ]
    assert [ast.unparse(n.value) for n in stamped] == ["msg.header.stamp"]  # the image's


def test_parameters_file_matches_what_the_nodes_declare(package):
    data = yaml.safe_load((package / "config" / "q1_follower.yaml").read_text())
    detector = data["color_detector"]["ros__parameters"]
    controller = dict(data["simple_controller"]["ros__parameters"])
    controller.update(
        {
            ros2_nodes.SAFETY_PREFIX + k: v
            for k, v in data["safety_layer"]["ros__parameters"].items()
        }
    )
    for node, given in (("color_detector", detector), ("simple_controller", controller)):
        declared = ros2_nodes.declared_parameters(node)
        assert set(given) == set(declared), node
        for key, value in given.items():
            # rclpy types a parameter by its default: the file's value must have that type.
            assert type(value) is type(declared[key]), (node, key, value)
            if isinstance(value, list):
                assert {type(v) for v in value} == {int}
    assert set(data) == {"color_detector", "simple_controller", "safety_layer"}


def test_readme_gives_the_corrected_test_command_and_says_what_was_run(package):
    text = (package / "README.md").read_text()
    commands = "\n".join(re.findall(r"```bash\n(.*?)```", text, flags=re.DOTALL))
    assert "cam2image" not in commands  # the article's broken line is explained, not run
    assert "ros2 run image_publisher image_publisher_node" in commands
    assert "-r image_raw:=/camera/image_raw" in commands
    assert "colcon build --packages-select q1_color_follower" in commands
    assert "ros2 launch q1_color_follower color_follower.launch.py" in commands
    assert "## What was and was not run" in text and "Nobody has run `colcon build`" in text


def test_write_package_refuses_to_overwrite_and_checks_the_parameters(tmp_path):
    target = write_package(tmp_path / "ws")
    with pytest.raises(FileExistsError, match="already exists: .* overwrite=True"):
        write_package(tmp_path / "ws")
    (target / "stale.txt").write_text("x")
    assert not (write_package(tmp_path / "ws", overwrite=True) / "stale.txt").exists()
    bad = tmp_path / "bad.yaml"
    bad.write_text("simple_controller:\n  ros__parameters:\n    kp: 1\n")
    with pytest.raises(params.ParameterError, match="kp = 1 is an integer"):
        write_package(tmp_path / "other", bad)
    assert not (tmp_path / "other" / "src").exists()
    with pytest.raises(FileNotFoundError, match="parent folder"):
        write_package(tmp_path / "no" / "ws")


def test_ros2_package_command_line(tmp_path, capsys):
    assert main([str(tmp_path / "q1_ws")]) == 0
    assert "colcon build --packages-select q1_color_follower" in capsys.readouterr().out
    assert main([str(tmp_path / "q1_ws")]) == 1
    said = capsys.readouterr().err
    assert f"{str(tmp_path / 'q1_ws' / 'src' / 'q1_color_follower')!r} already exists" in said
    assert "--force" in said and "overwrite" not in said
    assert main([str(tmp_path / "q1_ws"), "--force"]) == 0


# --- the nodes' logic, without ROS -----------------------------------------------------------
def test_declared_parameters_are_lesson_8s_with_rclpy_friendly_defaults():
    detector = ros2_nodes.declared_parameters("color_detector")
    assert detector == {k: p.default for k, p in params.SPEC["color_detector"].items()}
    controller = ros2_nodes.declared_parameters("simple_controller")
    assert controller["kp"] == 0.01 and controller["safety_layer.timeout"] == 0.5
    kinds = {"double": float, "integer": int, "string": str, "integer_array": list}
    for node in ("color_detector", "simple_controller"):
        for key, default in ros2_nodes.declared_parameters(node).items():
            section = "safety_layer" if key.startswith("safety_layer.") else node
            spec = params.SPEC[section][key.removeprefix("safety_layer.")]
            assert type(default) is kinds[spec.type]
    with pytest.raises(ValueError, match="color_detector"):
        ros2_nodes.declared_parameters("safety_layer")


def test_color_detector_core_is_the_articles_detector_with_the_images_stamp():
    core = ros2_nodes.ColorDetectorCore()
    bgr = images.load("left")
    detection, logs = core.on_image(bgr, 1_700_000_000_123_456_789)
    assert detection.stamp_ns == 1_700_000_000_123_456_789
    assert detection.target == vision.find_target(bgr)
    assert [level for level, _ in logs] == ["info", "debug"]  # found: once at INFO
    _, logs = core.on_image(bgr, 1)
    assert [level for level, _ in logs] == ["debug"]
    detection, logs = core.on_image(images.load("no_ball"), 2)
    assert detection is None and logs == [("info", "no target in the image")]
    assert core.on_image(images.load("no_ball"), 3) == (None, [])
    assert ros2_nodes.ColorDetectorCore.conversion_failed("bad")[0][0] == "error"


def test_color_detector_core_takes_rclpy_array_parameters_and_validates_them():
    # rclpy returns integer arrays as array('q'): a blue hue range instead of red finds nothing.
    core = ros2_nodes.ColorDetectorCore(
        {
            "lower1": array("q", [100, 100, 100]),
            "upper1": array("q", [120, 255, 255]),
            "lower2": array("q", [125, 100, 100]),
            "upper2": array("q", [130, 255, 255]),
        }
    )
    assert core.params.color_detector["upper1"] == [120, 255, 255]
    assert core.on_image(images.load("left"), 0)[0] is None
    big = ros2_nodes.ColorDetectorCore({"min_area": 10_000.0})
    assert big.on_image(images.load("left"), 0)[0] is None  # the ball is ~800 px
    with pytest.raises(params.ParameterError, match="kernel_size = 4"):
        ros2_nodes.ColorDetectorCore({"kernel_size": 4})
    with pytest.raises(params.ParameterError, match="does not declare kp"):
        ros2_nodes.ColorDetectorCore({"kp": 0.01})


def test_simple_controller_core_steers_like_the_article_through_the_safety_ramps():
    core = ros2_nodes.SimpleControllerCore()
    assert core.timer_period == pytest.approx(0.05)  # a tenth of the 0.5 s timeout
    # Target 100 px left of centre: the article commands angular.z = clamp(0.01 * 100) = 1.0
    # and linear.x = 0.05 (not centred); the safety layer starts at rest and ramps at
    # 10 rad/s^2 and 0.5 m/s^2, so after 0.05 s: 0.5 rad/s and 0.025 m/s.
    command, logs = core.on_target(220.0, 240.0, 10.0)
    assert (command.linear_x, command.angular_z) == (0.0, 0.0)
    assert logs[0][0] == "debug" and "error +100.0 px" in logs[0][1]
    command, _ = core.on_target(220.0, 240.0, 10.05)
    assert command.angular_z == pytest.approx(0.5) and command.linear_x == pytest.approx(0.025)
    command, _ = core.on_target(220.0, 240.0, 10.10)
    assert command.angular_z == pytest.approx(1.0) and command.linear_x == pytest.approx(0.05)
    assert core.on_timer(10.3) == (None, [])  # targets are fresh: the timer publishes nothing


def test_a_lost_target_stops_forward_motion_after_the_timeout():
    for on_lost, expected_w in (("stop", 0.0), ("search", -0.5)):
        core = ros2_nodes.SimpleControllerCore({"on_lost": on_lost})
        t = 0.0
        for _ in range(40):  # 2 s of a centred-right target: driving at 0.2 m/s
            core.on_target(330.0, 240.0, t)
            t += 0.05
        last = t - 0.05
        assert core.on_timer(last + 0.5)[0] is None  # not yet: at the timeout
        command, logs = core.on_timer(last + 0.55)
        assert [level for level, _ in logs] == ["warn"] and "on_lost = " + on_lost in logs[0][1]
        outputs = [core.on_timer(last + 0.55 + 0.05 * k)[0] for k in range(1, 30)]
        assert all(o.linear_x <= command.linear_x for o in outputs)
        assert outputs[-1].linear_x == 0.0  # 0.2 m/s ramps down at 0.5 m/s^2 within 0.4 s
        assert outputs[-1].angular_z == pytest.approx(expected_w)  # search: towards the right
        command, logs = core.on_target(320.0, 240.0, last + 3.0)
        assert logs[0] == ("info", "target back after 3.00 s")


def test_never_seen_means_lost_and_the_e_stop_holds_zero():
    core = ros2_nodes.SimpleControllerCore({"on_lost": "stop"})
    command, logs = core.on_timer(0.0)
    assert (command.linear_x, command.angular_z) == (0.0, 0.0)
    assert logs[0][0] == "warn" and "no target yet" in logs[0][1]
    for k in range(10):
        core.on_target(100.0, 240.0, 0.1 * (k + 1))
    command, logs = core.on_estop(True, 1.05)
    assert (command.linear_x, command.angular_z) == (0.0, 0.0)
    assert logs == [("error", "EMERGENCY STOP: /cmd_vel held at zero until released")]
    command, _ = core.on_target(100.0, 240.0, 1.1)
    assert (command.linear_x, command.angular_z) == (0.0, 0.0)
    assert core.on_timer(1.12)[0] == command  # the timer publishes the held zero too
    command, logs = core.on_estop(False, 1.2)
    assert logs == [("info", "e-stop released: waiting for a target")]
    assert (command.linear_x, command.angular_z) == (0.0, 0.0)


def test_a_clock_that_goes_back_restarts_without_releasing_the_e_stop():
    core = ros2_nodes.SimpleControllerCore()
    core.on_target(300.0, 240.0, 5.0)
    core.on_estop(True, 5.1)
    command, logs = core.on_target(300.0, 240.0, 1.0)  # ros2 bag play --loop
    assert logs[0][0] == "warn" and "clock went back" in logs[0][1]
    assert core.safety.stopped and (command.linear_x, command.angular_z) == (0.0, 0.0)


def test_every_log_line_has_a_level_the_nodes_can_call():
    core = ros2_nodes.SimpleControllerCore()
    lines = core.on_timer(0.0)[1] + core.on_target(1.0, 1.0, 0.1)[1]
    lines += core.on_estop(True, 0.2)[1] + core.on_estop(False, 0.3)[1]
    lines += ros2_nodes.ColorDetectorCore().on_image(images.load("left"), 0)[1]
    assert lines and {level for level, _ in lines} <= set(ros2_nodes.LEVELS)


class _CallSites:
    """Records the (file, line) each logger method is called from: rclpy refuses a call site
    that logs at two severities (ValueError 'Logger severity cannot be changed between calls')."""

    def __init__(self):
        self.sites, self.lines = {}, []

    def __getattr__(self, method):
        def record(text):
            caller = sys._getframe(1)
            self.sites.setdefault((caller.f_code.co_filename, caller.f_lineno), set()).add(method)
            self.lines.append((method, text))

        return record


def test_log_lines_reach_the_logger_from_one_call_site_per_level(package):
    lines = [(level, f"{level} {k}") for k in range(2) for level in ros2_nodes.LEVELS]
    logger = _CallSites()
    ros2_nodes.log(logger, lines)
    assert logger.lines == lines  # each level to the rclpy method of that name, in order
    assert all(len(methods) == 1 for methods in logger.sites.values())
    assert len(logger.sites) == len(ros2_nodes.LEVELS)
    with pytest.raises(ValueError, match="'fatal'"):
        ros2_nodes.log(logger, [("fatal", "x")])
    for node in ("color_detector", "simple_controller"):
        tree = _tree(package / PACKAGE / f"{node}.py")
        assert not _calls(tree, "getattr")  # no level chosen at run time at one call site
        assert _calls(tree, "log") and all(
            ast.unparse(c.args[0]) == "self.get_logger()" for c in _calls(tree, "log")
        )


def test_the_safety_layers_events_reach_the_nodes_logger(package):
    import logging

    python_logger = logging.getLogger("q1course.safety")
    saved = python_logger.level, python_logger.propagate
    logger = _CallSites()
    handler = ros2_nodes.forward_logging(logger)
    try:
        core = ros2_nodes.SimpleControllerCore()
        core.on_target(300.0, 240.0, 0.0)
        core.safety.step(None, 1.0)  # no command for 1 s: the watchdog's WARNING
        core.on_estop(True, 1.1)  # the e-stop's ERROR
    finally:
        python_logger.removeHandler(handler)
        python_logger.setLevel(saved[0])
        python_logger.propagate = saved[1]
    methods = {method for method, text in logger.lines if text.startswith("q1course.safety: ")}
    assert {"warn", "error"} <= methods
    assert all(len(m) == 1 for m in logger.sites.values())
    tree = _tree(package / PACKAGE / "simple_controller.py")
    assert [ast.unparse(c.args[0]) for c in _calls(tree, "forward_logging")] == [
        "self.get_logger()"
    ]
