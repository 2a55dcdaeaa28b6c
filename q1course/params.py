"""The follower's parameters in one YAML file, in the layout of a ROS 2 parameters file.

The article: parameters (camera intrinsics, gains, speed limits) belong in YAML files loaded at
start, never hard-coded. The course's file is ``q1course/assets/config/q1_follower.yaml``
(:data:`DEFAULT_PATH`, installed with the package), one section per node, exactly what
``ros2 launch`` hands to nodes (lesson 9 does)::

    color_detector:
      ros__parameters:
        lower1: [0, 100, 100]
        ...
    simple_controller:
      ros__parameters:
        kp: 0.01
        ...
    safety_layer:
      ros__parameters:
        max_linear: 0.2
        ...

:func:`load` reads and validates it: an unknown node or key, a value of the wrong type or out of
range is a :class:`ParameterError` naming the key, the value, what is allowed, and the file's line.
Types are ROS 2's and as strict: a ``double`` parameter given ``30`` (an integer) is an error,
as ``ros2 run`` would report it. A key left out keeps its default (:data:`SPEC`, the code's
defaults), as a declared ROS 2 parameter does. :class:`FollowerParams` then builds the stages:
:meth:`~FollowerParams.detector`, :meth:`~FollowerParams.controller` and
:meth:`~FollowerParams.safety`.

Camera intrinsics are not in this file: in ROS they come from the camera driver's
``camera_info`` (here ``world.intrinsics``); the controller's ``image_width`` and
``image_center_x`` are the part of them its pixel rule needs.
"""

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import yaml

from q1course import ASSETS, vision
from q1course.controller import PController
from q1course.safety import SafetyLayer

DEFAULT_PATH = ASSETS / "config" / "q1_follower.yaml"
"""The shipped parameters file: the article's numbers and the course's safety limits."""


class Param(NamedTuple):
    """One declared parameter: ROS 2 type, default, allowed range (or choices) and unit."""

    type: str  # "double", "integer", "string" or "integer_array" (ROS 2's names)
    default: object
    low: float = -math.inf  # allowed range: low < value (low_open) or low <= value, value <= high
    high: float = math.inf
    unit: str = ""
    low_open: bool = False
    choices: tuple = ()  # strings: the allowed values
    length: int = 0  # arrays: the number of items
    highs: tuple = ()  # arrays: each item's own maximum, where they differ (HSV: hue 0..179)


def _hsv(default):
    return Param(
        "integer_array",
        list(default),
        0,
        255,
        "OpenCV HSV (hue 0..179)",
        length=3,
        highs=(179, 255, 255),
    )


SPEC = {
    "color_detector": {
        "lower1": _hsv(vision.RED[0].lower),
        "upper1": _hsv(vision.RED[0].upper),
        "lower2": _hsv(vision.RED[1].lower),
        "upper2": _hsv(vision.RED[1].upper),
        "kernel_size": Param("integer", 5, 1, 31, "px (odd)"),
        "min_area": Param("double", 0.0, 0, 1e7, "px"),
    },
    "simple_controller": {
        "kp": Param("double", 0.01, 0, 1, "rad/s per px", low_open=True),
        "image_width": Param("integer", 640, 16, 4096, "px"),
        "image_center_x": Param("double", 320.0, 0, 4096, "px"),
        "max_angular": Param("double", 1.0, 0, 10, "rad/s", low_open=True),
        "v_fast": Param("double", 0.2, 0, 1, "m/s"),
        "v_slow": Param("double", 0.05, 0, 1, "m/s"),
        "center_tolerance": Param("double", 30.0, 0, 4096, "px"),
        "on_lost": Param("string", "search", choices=("search", "stop")),
        "search_rate": Param("double", 0.5, 0, 10, "rad/s", low_open=True),
        "stop_area": Param("double", 0.0, 0, 1e7, "px (0: never stop)"),
    },
    "safety_layer": {
        "max_linear": Param("double", 0.2, 0, 1, "m/s", low_open=True),
        "max_angular": Param("double", 1.0, 0, 10, "rad/s", low_open=True),
        "max_linear_accel": Param("double", 0.5, 0, 10, "m/s^2", low_open=True),
        "max_angular_accel": Param("double", 10.0, 0, 100, "rad/s^2", low_open=True),
        "timeout": Param("double", 0.5, 0, 10, "s", low_open=True),
    },
}
"""Every node's parameters as a ROS 2 node would declare them (the defaults are the code's)."""


class ParameterError(ValueError):
    """A parameters file that cannot be used; ``key`` (``node.name``), ``value`` and ``line``."""

    def __init__(self, message, key=None, value=None, line=None, source=None):
        where = f"{source}, line {line}: " if line is not None else f"{source}: " if source else ""
        super().__init__(where + message)
        self.key, self.value, self.line = key, value, line


def _allowed(param):
    if param.choices:
        return "one of " + ", ".join(repr(c) for c in param.choices)
    low = "(" if param.low_open else "["
    text = f"{low}{param.low:g}, {param.high:g}]"
    return f"{text} {param.unit}".rstrip()


def _check_value(node, name, value, param, line, source):
    key = f"{node}.{name}"

    def fail(problem):
        raise ParameterError(
            f"{key} = {value!r} {problem}; allowed: {_allowed(param)}", key, value, line, source
        )

    kind = param.type
    if kind == "string":
        if not isinstance(value, str):
            fail(f"is a {type(value).__name__}, not a string")
        if value not in param.choices:
            fail("is not a known choice")
        return value
    if kind == "integer_array":
        if not isinstance(value, list) or len(value) != param.length:
            fail(f"is not a list of {param.length} integers")
        for item, high in zip(value, param.highs or (param.high,) * param.length):
            if isinstance(item, bool) or not isinstance(item, int):
                fail(f"holds {item!r}, not an integer")
            if not param.low <= item <= high:
                fail(f"holds {item}, out of range")
        return list(value)
    if kind == "integer" and (isinstance(value, bool) or not isinstance(value, int)):
        fail(f"is a {type(value).__name__}, not an integer")
    if kind == "double":
        if isinstance(value, int) and not isinstance(value, bool):
            fail(
                f"is an integer, not a double (write {value}.0: ROS 2 rejects an integer for a "
                f"double parameter)"
            )
        if not isinstance(value, float):
            fail(f"is a {type(value).__name__}, not a double")
    if (
        math.isnan(value)
        or value > param.high
        or value < param.low
        or (param.low_open and value == param.low)
    ):
        fail("is out of range")
    if name == "kernel_size" and value % 2 == 0:
        fail("is even: the open/close kernel needs an odd size")
    return value


def _lines(text):
    """``{(node, name): line}`` (1-based) from PyYAML's node marks, plus the nodes' own lines."""
    lines = {}
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    if not isinstance(root, yaml.MappingNode):
        return lines
    for node_key, node_value in root.value:
        lines[(node_key.value, None)] = node_key.start_mark.line + 1
        if not isinstance(node_value, yaml.MappingNode):
            continue
        for section_key, section in node_value.value:
            lines[(node_key.value, section_key.value)] = section_key.start_mark.line + 1
            if isinstance(section, yaml.MappingNode):
                for key, value in section.value:
                    where = (node_key.value, "ros__parameters", key.value)
                    lines[where] = value.start_mark.line + 1
    return lines


def _validate(data, lines, source):
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ParameterError(
            f"the file must map node names to {{ros__parameters: ...}}, got a "
            f"{type(data).__name__}",
            source=source,
            line=1,
        )
    values = {node: {name: p.default for name, p in spec.items()} for node, spec in SPEC.items()}
    for node, section in data.items():
        if node not in SPEC:
            raise ParameterError(
                f"unknown node {node!r}; known: {', '.join(SPEC)}",
                key=node,
                line=lines.get((node, None)),
                source=source,
            )
        if not isinstance(section, dict) or set(section) != {"ros__parameters"}:
            raise ParameterError(
                f"{node} must hold exactly one key, ros__parameters, got {section!r}",
                key=node,
                line=lines.get((node, None)),
                source=source,
            )
        given = section["ros__parameters"] or {}
        if not isinstance(given, dict):
            raise ParameterError(
                f"{node}.ros__parameters must map names to values, got {given!r}",
                key=node,
                line=lines.get((node, "ros__parameters")),
                source=source,
            )
        for name, value in given.items():
            line = lines.get((node, "ros__parameters", name))
            if name not in SPEC[node]:
                raise ParameterError(
                    f"unknown parameter {node}.{name} (= {value!r}); {node} "
                    f"declares: {', '.join(SPEC[node])}",
                    f"{node}.{name}",
                    value,
                    line,
                    source,
                )
            values[node][name] = _check_value(node, name, value, SPEC[node][name], line, source)
    detector = values["color_detector"]
    for k in (1, 2):  # vision.find_target would refuse it at the first frame; here, with its line
        lower, upper = detector[f"lower{k}"], detector[f"upper{k}"]
        if any(low > high for low, high in zip(lower, upper)):
            raise ParameterError(
                f"color_detector.lower{k} = {lower!r} lies above upper{k} = {upper!r} in a "
                f"channel, a range that matches nothing; allowed: lower{k} <= upper{k} in H, S, V",
                f"color_detector.lower{k}",
                lower,
                lines.get(("color_detector", "ros__parameters", f"lower{k}")),
                source,
            )
    controller = values["simple_controller"]
    if controller["image_center_x"] > controller["image_width"]:
        raise ParameterError(
            f"simple_controller.image_center_x = {controller['image_center_x']!r} "
            f"lies outside the image; allowed: [0, image_width = "
            f"{controller['image_width']}] px",
            "simple_controller.image_center_x",
            controller["image_center_x"],
            lines.get(("simple_controller", "ros__parameters", "image_center_x")),
            source,
        )
    if controller["search_rate"] > controller["max_angular"]:
        raise ParameterError(
            f"simple_controller.search_rate = {controller['search_rate']!r} is "
            f"above max_angular; allowed: (0, max_angular = "
            f"{controller['max_angular']:g}] rad/s",
            "simple_controller.search_rate",
            controller["search_rate"],
            lines.get(("simple_controller", "ros__parameters", "search_rate")),
            source,
        )
    return values


@dataclass(frozen=True)
class FollowerParams:
    """Validated parameters of the three nodes, and the stages built from them.

    Attributes
    ----------
    color_detector, simple_controller, safety_layer : dict
        Parameter name -> value, every declared parameter present.
    source : str
        Where they were read from.
    """

    color_detector: dict
    simple_controller: dict
    safety_layer: dict
    source: str = "<defaults>"

    def ranges(self):
        """The detector's two HSV ranges as ``vision.HSVRange`` pairs (like ``vision.RED``)."""
        p = self.color_detector
        return (
            vision.HSVRange(tuple(p["lower1"]), tuple(p["upper1"])),
            vision.HSVRange(tuple(p["lower2"]), tuple(p["upper2"])),
        )

    def detector(self):
        """``bgr -> Target | None``: :func:`vision.find_target` with these settings."""
        p = self.color_detector
        return functools.partial(
            vision.find_target,
            ranges=self.ranges(),
            kernel_size=p["kernel_size"],
            min_area=p["min_area"],
        )

    def controller(self):
        """A :class:`~q1course.controller.PController` with these settings."""
        p = dict(self.simple_controller)
        p["stop_area"] = p["stop_area"] or None  # 0 in the file: never stop (the article)
        return PController(**p)

    def safety(self):
        """A :class:`~q1course.safety.SafetyLayer` with these settings."""
        return SafetyLayer(**self.safety_layer)

    def replace(self, node, **values):
        """A copy with ``values`` changed in ``node``'s section, validated like the file.

        Like ``ros2 param set`` or a second parameters file given after the first.
        """
        data = {name: {"ros__parameters": dict(getattr(self, name))} for name in SPEC}
        if node not in SPEC:
            raise ParameterError(f"unknown node {node!r}; known: {', '.join(SPEC)}", key=node)
        data[node]["ros__parameters"].update(values)
        return FollowerParams(
            **_validate(data, {}, f"{self.source} (replaced)"), source=f"{self.source} (replaced)"
        )

    def to_yaml(self):
        """The parameters as the text of a ROS 2 parameters file."""
        data = {name: {"ros__parameters": dict(getattr(self, name))} for name in SPEC}
        return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def loads(text, source="<string>"):
    """Validate the text of a parameters file (see :func:`load`)."""
    try:
        data = yaml.safe_load(text)
        lines = _lines(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        problem = getattr(error, "problem", None) or str(error)
        raise ParameterError(
            f"not valid YAML: {problem}",
            line=None if mark is None else mark.line + 1,
            source=source,
        ) from None
    return FollowerParams(**_validate(data, lines, source), source=source)


def load(path=DEFAULT_PATH):
    """Read and validate a ROS 2 parameters file (default: the shipped :data:`DEFAULT_PATH`).

    Raises
    ------
    ParameterError
        Unknown node or key, wrong type, out of range, or not YAML; the message names the key,
        the value, what is allowed and the line.
    FileNotFoundError
        No such file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"parameters file {str(path)!r} does not exist")
    return loads(path.read_text(encoding="utf-8"), source=path.name)


def defaults():
    """The code's defaults as :class:`FollowerParams` (what the shipped file must say too)."""
    return FollowerParams(
        **{node: {name: p.default for name, p in spec.items()} for node, spec in SPEC.items()}
    )
