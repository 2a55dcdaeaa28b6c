"""What the ROS 2 nodes of ``q1_color_follower`` do, as plain Python without rclpy.

The generated package (:mod:`q1course.ros2_package`) has two nodes, the article's. Each is a thin
rclpy adapter: it declares its parameters, converts messages, and hands everything else to one
of the classes here, whose methods are pure functions of their inputs and the node's state —
so the course tests them without ROS, and the nodes on a robot run exactly this code::

    /camera/image_raw --> color_detector: ColorDetectorCore.on_image(bgr, stamp_ns)
                              --> /target_position (PointStamped, the image's stamp copied)
    /target_position  --> simple_controller: SimpleControllerCore.on_target(x, y, now)
    (timer)           -->                    SimpleControllerCore.on_timer(now)
    /emergency_stop   -->                    SimpleControllerCore.on_estop(active, now)
                              --> /cmd_vel (Twist, through lesson 8's SafetyLayer)

What the article's nodes leave out and these do:

* the target's stamp is the image's (``header.stamp``), not the processing time, so the latency
  from camera to command can be measured from stamps;
* a target lost for longer than the safety layer's ``timeout`` makes the controller command its
  ``on_lost`` behaviour (``stop``: a zero Twist; ``search``: turn in place, never forward) instead
  of driving on with the last command, and the safety layer clamps, limits acceleration and holds
  an emergency stop;
* logging at the right levels: every frame at DEBUG (a 30 Hz INFO log floods the console),
  changes (target found, back) at INFO, a target lost for longer than the timeout and a clock
  that jumps back at WARN, the e-stop and failed conversions at ERROR. Each call returns its
  log lines as ``(level, text)``, level one of :data:`LEVELS`, and the node hands them to its
  rclpy logger with :func:`log`; :func:`forward_logging` sends the safety layer's own events
  (Python logging) there too.

Parameters. Each node declares :func:`declared_parameters` (names and defaults from
:data:`q1course.params.SPEC`, lesson 8's file); ``simple_controller`` declares the safety
layer's too, as ``safety_layer.<name>``. The values the node reads go through lesson 8's
validation (:mod:`q1course.params`), so a bad value stops the node with the same message as
in the course.
"""

import logging
import math
from dataclasses import dataclass

from q1course import params as _params
from q1course.vision import Target

LEVELS = ("debug", "info", "warn", "error")
"""Log levels of the cores' log lines: the rclpy logger methods the nodes call."""

SAFETY_PREFIX = "safety_layer."
"""``simple_controller`` declares the safety layer's parameters under this prefix."""


def log(logger, lines):
    """Pass a core's ``(level, text)`` lines to an rclpy logger, one call site per level.

    rclpy remembers the severity of every logging call site (file, line) and raises
    ``ValueError: Logger severity cannot be changed between calls`` when one line logs at another
    level, so ``getattr(logger, level)(text)`` would kill a node at its first change of level.
    """
    for level, text in lines:
        if level == "debug":
            logger.debug(text)
        elif level == "info":
            logger.info(text)
        elif level == "warn":
            logger.warn(text)  # noqa: G010 - rclpy's RcutilsLogger.warn, in every ROS 2 release
        elif level == "error":
            logger.error(text)
        else:
            raise ValueError(f"log level must be one of {', '.join(LEVELS)}, got {level!r}")


class _RclpyHandler(logging.Handler):
    """Python logging records -> an rclpy logger, through :func:`log`."""

    def __init__(self, logger):
        super().__init__()
        self._logger = logger

    def emit(self, record):
        levels = ((logging.ERROR, "error"), (logging.WARNING, "warn"), (logging.INFO, "info"))
        level = next((name for number, name in levels if record.levelno >= number), "debug")
        log(self._logger, [(level, f"{record.name}: {record.getMessage()}")])


def forward_logging(logger, name="q1course.safety"):
    """Send the Python logger ``name``'s records (default the safety layer's events) to rclpy's
    ``logger``, and no longer to Python's own handlers.

    Without it a node's safety events (watchdog, rejected commands) would reach the console
    through Python's last-resort handler, unformatted and outside ROS's log. rclpy's level for
    ``logger`` decides what is shown. Returns the handler (``logging.getLogger(name)
    .removeHandler`` undoes it).
    """
    handler = _RclpyHandler(logger)
    python_logger = logging.getLogger(name)
    python_logger.addHandler(handler)
    python_logger.setLevel(logging.DEBUG)
    python_logger.propagate = False
    return handler


def declared_parameters(node):
    """``{name: default}`` of every parameter node ``node`` declares, in declaration order.

    ``node`` is ``"color_detector"`` or ``"simple_controller"`` (which declares the safety
    layer's parameters too, prefixed :data:`SAFETY_PREFIX`).
    """
    if node == "color_detector":
        return {name: p.default for name, p in _params.SPEC["color_detector"].items()}
    if node == "simple_controller":
        declared = {name: p.default for name, p in _params.SPEC["simple_controller"].items()}
        declared.update(
            {SAFETY_PREFIX + name: p.default for name, p in _params.SPEC["safety_layer"].items()}
        )
        return declared
    raise ValueError(f"node must be 'color_detector' or 'simple_controller', got {node!r}")


def _plain(value):
    # rclpy returns array parameters as array.array; lesson 8's validation expects lists.
    return value if isinstance(value, (str, int, float, bool)) else list(value)


def _validated(node, values):
    """Lesson 8's FollowerParams with ``values`` (the node's parameters) in place of defaults."""
    unknown = sorted(set(values) - set(declared_parameters(node)))
    if unknown:
        raise _params.ParameterError(f"{node} does not declare {', '.join(unknown)}")
    sections = {"color_detector": {}, "simple_controller": {}, "safety_layer": {}}
    for name, value in values.items():
        if name.startswith(SAFETY_PREFIX):
            sections["safety_layer"][name[len(SAFETY_PREFIX) :]] = _plain(value)
        else:
            sections[node][name] = _plain(value)
    result = _params.defaults()
    for section, given in sections.items():
        if given:
            result = result.replace(section, **given)
    return result


@dataclass(frozen=True)
class Detection:
    """What ``color_detector`` publishes for one image (a ``PointStamped``), or would.

    Attributes
    ----------
    stamp_ns : int
        The image's header stamp in nanoseconds, copied into the PointStamped's header.
    target : Target
        Centroid (pixels) and area (pixels); ``point.x, point.y = target.x, target.y``,
        ``point.z = 0`` as in the article.
    """

    stamp_ns: int
    target: Target


class ColorDetectorCore:
    """``color_detector``'s logic: BGR image -> :class:`Detection` or nothing.

    Parameters
    ----------
    values : dict
        The node's parameter values (any subset of :func:`declared_parameters`; the rest keep
        their defaults).
    """

    def __init__(self, values=None):
        self.params = _validated("color_detector", dict(values or {}))
        self._detect = self.params.detector()
        self._seen = None  # None before the first image, then whether the last one had a target

    def on_image(self, bgr, stamp_ns):
        """Run the detector on one image.

        Returns
        -------
        (Detection or None, list of (level, text))
            ``None``: publish nothing (the article's behaviour when no red is found).
        """
        target = self._detect(bgr)
        logs = []
        seen = target is not None
        if seen and self._seen is not True:
            logs.append(("info", f"target found at ({target.x:.0f}, {target.y:.0f}) px"))
        elif not seen and self._seen is not False:
            logs.append(("info", "no target in the image"))
        if seen:
            logs.append(
                (
                    "debug",
                    (f"target ({target.x:.1f}, {target.y:.1f}) px, area {target.area:.0f} px"),
                )
            )
        self._seen = seen
        return (Detection(int(stamp_ns), target) if seen else None), logs

    @staticmethod
    def conversion_failed(error):
        """The log line for an image cv_bridge could not convert (the frame is skipped)."""
        return [("error", f"could not convert the image to bgr8, frame skipped: {error}")]


class SimpleControllerCore:
    """``simple_controller``'s logic: targets -> P controller -> safety layer -> Twist.

    Parameters
    ----------
    values : dict
        The node's parameter values: ``simple_controller``'s and ``safety_layer.<name>``.

    Attributes
    ----------
    timer_period : float
        Seconds between :meth:`on_timer` calls the node should make: a tenth of the safety
        timeout, so a lost target is noticed at most 10 % late.
    """

    def __init__(self, values=None):
        self.params = _validated("simple_controller", dict(values or {}))
        self.controller = self.params.controller()
        self.safety = self.params.safety()
        self.timeout = self.safety.timeout
        self.timer_period = self.timeout / 10
        self._last_target = None  # time (s) of the last target
        self._lost_logged = False
        self._last_now = None

    def _tick(self, now, logs):
        """Accept the clock ``now`` (s); a clock that went back (a bag played again with
        ``--loop``, a restarted simulator) starts the controller and safety layer afresh,
        keeping a latched e-stop latched."""
        if self._last_now is not None and now < self._last_now:
            text = (
                f"clock went back from {self._last_now:.3f} s to {now:.3f} s: controller "
                f"and safety layer restarted"
            )
            logs.append(("warn", text))
            stopped = self.safety.stopped
            self.safety.reset()
            if stopped:
                self.safety.estop()
            self.controller.reset()
            self._last_target = None
            self._lost_logged = False
        self._last_now = now

    def _publish(self, command, now, logs):
        safe = self.safety.step(command, now)
        if self.safety.stopped:
            logs.append(("debug", "e-stop latched: publishing zero"))
        elif command is not None and (safe.linear_x, safe.angular_z) != (
            command.linear_x,
            command.angular_z,
        ):
            text = (
                f"safety layer: {command.linear_x:.2f} m/s, {command.angular_z:+.2f} rad/s "
                f"-> {safe.linear_x:.2f}, {safe.angular_z:+.2f}"
            )
            logs.append(("debug", text))
        return safe

    def on_target(self, x, y, now):
        """A ``/target_position`` arrived at ``now`` (s): the Twist to publish on ``/cmd_vel``.

        Returns
        -------
        (Twist, list of (level, text))
        """
        logs = []
        self._tick(now, logs)
        if self._lost_logged:
            logs.append(
                (
                    "info",
                    f"target back after {now - self._last_target:.2f} s"
                    if self._last_target is not None
                    else "target found",
                )
            )
            self._lost_logged = False
        self._last_target = now
        command = self.controller(Target(x=float(x), y=float(y), area=math.nan))
        text = (
            f"error {self.controller.last_error:+.1f} px -> linear.x "
            f"{command.linear_x:.2f} m/s, angular.z {command.angular_z:+.3f} rad/s"
        )
        logs.append(("debug", text))
        return self._publish(command, now, logs), logs

    def on_timer(self, now):
        """The periodic check at ``now`` (s): once the target has been lost for longer than the
        safety ``timeout``, the ``on_lost`` command (zero with ``stop``, turning in place with
        ``search``) is published every tick; otherwise nothing (targets drive the output).

        Returns
        -------
        (Twist or None, list of (level, text))
        """
        logs = []
        self._tick(now, logs)
        lost_for = math.inf if self._last_target is None else now - self._last_target
        if lost_for <= self.timeout and not self.safety.stopped:
            return None, logs
        if not self._lost_logged and not self.safety.stopped:
            since = "yet" if self._last_target is None else f"for {lost_for:.2f} s"
            text = (
                f"no target {since} (timeout {self.timeout:g} s): "
                f"on_lost = {self.controller.on_lost}"
            )
            logs.append(("warn", text))
            self._lost_logged = True
        return self._publish(self.controller(None), now, logs), logs

    def on_estop(self, active, now):
        """``/emergency_stop`` (std_msgs/Bool): True latches the e-stop, False releases it.

        Returns
        -------
        (Twist, list of (level, text))
            Zero on an e-stop; the rest state after a release.
        """
        logs = []
        self._tick(now, logs)
        if active:
            if not self.safety.stopped:
                logs.append(("error", "EMERGENCY STOP: /cmd_vel held at zero until released"))
            self.safety.estop()
        else:
            if self.safety.stopped:
                logs.append(("info", "e-stop released: waiting for a target"))
            self.safety.reset()
            self.controller.reset()
            self._last_target = None
            self._lost_logged = False
        return self.safety.step(None, now), logs
