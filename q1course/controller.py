"""Target to motor command: the article's ``simple_controller`` node without ROS.

The article's rule, its names kept::

    error = image_center_x - target_x                               # pixels, + target left
    angular.z = clamp(kp * error, -max_angular, max_angular)        # rad/s, + turn left
    linear.x = v_fast if abs(error) < center_tolerance else v_slow  # m/s

The course adds what the article leaves open: a command when there is no target (``on_lost``:
turn in place towards where the target was last seen, or stop) and ``stop_area`` (stop driving
when the blob is that large). Every command has ``|angular_z| <= max_angular`` and ``linear_x``
one of 0, ``v_slow``, ``v_fast``.
"""

import math
from dataclasses import dataclass

from q1course._checks import integer, one_of, real_number
from q1course.camera import Q1_CAMERA

_LOST_BEHAVIOURS = ("search", "stop")


@dataclass(frozen=True)
class Twist:
    """A velocity command for a differential-drive base, as ``geometry_msgs/Twist``.

    Attributes
    ----------
    linear_x : float
        Forward speed in m/s.
    angular_z : float
        Yaw rate in rad/s, positive counter-clockwise seen from above (turn left).
    """

    linear_x: float = 0.0
    angular_z: float = 0.0


class PController:
    """The article's proportional steering controller.

    Parameters
    ----------
    kp : float
        Steering gain in rad/s per pixel of error (article: 0.01), > 0.
    image_width : int
        Image width in pixels (article: 640), > 0.
    max_angular : float
        Limit on ``|angular_z|`` in rad/s (article: 1.0), > 0.
    v_fast, v_slow : float
        Forward speed in m/s when the target is centred / not centred (article: 0.2, 0.05), >= 0.
    center_tolerance : float
        Speed switch, pixels (article: 30), >= 0: ``v_fast`` when ``|error| <
        center_tolerance``, else ``v_slow``. Steering acts inside the band too.
    on_lost : {"search", "stop"}
        The command without a target: "search" (default) turns in place at ``search_rate``
        towards the side the target was last seen on (left if never seen); "stop" is a zero
        Twist.
    search_rate : float or None
        Yaw rate in rad/s while searching, 0 < search_rate <= max_angular; ``None`` (default)
        means 0.5 rad/s, or ``max_angular`` if that is lower.
    image_center_x : float or None
        Column in pixels that counts as straight ahead; default the article's
        ``image_width / 2``. The pinhole axis is at ``(image_width - 1) / 2`` (pass
        ``intrinsics.cx`` for it): half a pixel, 0.001 rad at 640 px.
    stop_area : float or None
        Blob area in pixels at or above which ``linear_x = 0`` (the ball is reached);
        ``None`` (default) never stops, like the article.

    Attributes
    ----------
    last_error : float or None
        Pixel error of the last call (``None`` if that call had no target), for logging.

    Examples
    --------
    >>> from q1course.vision import Target
    >>> PController()(Target(x=220.0, y=240.0, area=900.0))
    Twist(linear_x=0.05, angular_z=1.0)
    """

    def __init__(
        self,
        kp=0.01,
        image_width=640,
        max_angular=1.0,
        v_fast=0.2,
        v_slow=0.05,
        center_tolerance=30,
        on_lost="search",
        search_rate=None,
        image_center_x=None,
        stop_area=None,
    ):
        self.kp = real_number("kp", kp, minimum=0, strict=True)
        self.image_width = integer("image_width", image_width, minimum=1)
        self.max_angular = real_number("max_angular", max_angular, minimum=0, strict=True)
        self.v_fast = real_number("v_fast", v_fast, minimum=0)
        self.v_slow = real_number("v_slow", v_slow, minimum=0)
        self.center_tolerance = real_number("center_tolerance", center_tolerance, minimum=0)
        self.on_lost = one_of("on_lost", on_lost, _LOST_BEHAVIOURS)
        if search_rate is None:
            search_rate = min(0.5, self.max_angular)
        self.search_rate = real_number("search_rate", search_rate, minimum=0, strict=True)
        if self.search_rate > self.max_angular:
            raise ValueError(
                f"search_rate must be <= max_angular ({self.max_angular} rad/s), "
                f"got {self.search_rate!r}"
            )
        if image_center_x is None:
            image_center_x = self.image_width / 2
        self.image_center_x = real_number("image_center_x", image_center_x)
        if not 0 <= self.image_center_x <= self.image_width:
            raise ValueError(
                f"image_center_x must lie in [0, image_width={self.image_width}] pixels, "
                f"got {self.image_center_x!r}"
            )
        self.stop_area = (
            None
            if stop_area is None
            else real_number("stop_area", stop_area, minimum=0, strict=True)
        )
        self.last_error = None
        self._last_side = 1.0  # +1: last seen left of centre (or never seen), -1: right

    def reset(self):
        """Forget the last error and the side the target was last seen on."""
        self.last_error = None
        self._last_side = 1.0

    def __call__(self, target):
        """The command for one detection.

        Parameters
        ----------
        target : vision.Target or None
            The detected centroid (``target.x`` in pixels is used), or ``None`` if not seen.

        Returns
        -------
        Twist
            ``linear_x`` in m/s, ``angular_z`` in rad/s.
        """
        if target is None:
            self.last_error = None
            if self.on_lost == "stop":
                return Twist(0.0, 0.0)
            return Twist(0.0, self._last_side * self.search_rate)
        try:
            target_x = float(target.x)
        except (AttributeError, TypeError, ValueError):
            raise TypeError(
                f"target must be a vision.Target (with .x in pixels) or None, got {target!r}"
            ) from None
        if not math.isfinite(target_x):
            raise ValueError(f"target.x must be a finite pixel column, got {target_x!r}")

        error = self.image_center_x - target_x
        angular_z = min(max(self.kp * error, -self.max_angular), self.max_angular)
        linear_x = self.v_fast if abs(error) < self.center_tolerance else self.v_slow
        if self.stop_area is not None and float(target.area) >= self.stop_area:
            linear_x = 0.0

        self.last_error = error
        if error != 0:
            self._last_side = math.copysign(1.0, error)
        return Twist(linear_x=linear_x, angular_z=angular_z)


def article_controller(intrinsics, **overrides):
    """The article's controller for another camera: the same steering per radian of bearing.

    ``kp = 0.01 * 529.08 / fx`` rad/s per pixel and ``center_tolerance = 30 * fx / 529.08``
    pixels, where 529.08 px is the focal length of the Q1's camera at 640x480 (the course's
    camera model): kp = 0.02 and 15 px at 320x240, exactly ``PController()`` at 640x480.

    Parameters
    ----------
    intrinsics : camera.Intrinsics
        The camera the controller's pixels come from (e.g. ``world.intrinsics``).
    **overrides
        Any other :class:`PController` argument; ``kp`` or ``center_tolerance`` given here win.
    """
    scale = Q1_CAMERA.fx / intrinsics.fx
    arguments = {
        "kp": 0.01 * scale,
        "image_width": intrinsics.width,
        "center_tolerance": 30 / scale,
    }
    arguments.update(overrides)
    return PController(**arguments)


class StopAtDistance:
    """The article's steering that stops ``stop_distance`` metres from the ball, measured in 3-D.

    Lesson 4's ``PController(stop_area=...)`` guesses the distance from the blob's area; a depth
    camera measures it. This wraps a steering controller and sets ``linear_x = 0`` while the
    target's ``distance`` (metres, robot centre to ball centre, e.g. from
    :func:`q1course.points.find_ball_3d`) is at most ``stop_distance``; steering goes on, so the
    robot keeps facing the ball, and it drives again when the ball moves away.

    Parameters
    ----------
    steering : PController
        The steering (and its lost-target behaviour); default the article's at 640 px.
    stop_distance : float
        Metres, > 0 (e.g. 0.25).
    """

    def __init__(self, steering=None, stop_distance=0.25):
        self.steering = PController() if steering is None else steering
        if not callable(self.steering):
            raise TypeError(
                f"steering must be a controller (Target | None -> Twist), got {steering!r}"
            )
        self.stop_distance = real_number("stop_distance", stop_distance, minimum=0, strict=True)

    @property
    def image_width(self):
        """The steering's image width in pixels (the loop checks it against the camera's)."""
        return getattr(self.steering, "image_width", None)

    def reset(self):
        """Reset the steering's memory (last error, last side seen)."""
        if hasattr(self.steering, "reset"):
            self.steering.reset()

    def __call__(self, target):
        """The command for one 3-D detection (anything with ``.x`` pixels and ``.distance`` m)."""
        command = self.steering(target)
        if target is None:
            return command
        try:
            distance = float(target.distance)
        except (AttributeError, TypeError, ValueError):
            raise TypeError(
                f"target must have a distance in metres (a 3-D target), got {target!r}"
            ) from None
        if distance <= self.stop_distance:
            return Twist(0.0, command.angular_z)
        return command
