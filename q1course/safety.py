"""Between the controller and the wheels: speed limits, acceleration limits, a watchdog, an e-stop.

The article's advice for a real robot is "safety first: clamp speeds to the minimum, have an
emergency stop". :class:`SafetyLayer` is that, as one small object that sits on ``/cmd_vel``
between ``simple_controller`` and the wheel driver. Once per frame ``step(command, t)`` takes the
controller's latest :class:`~q1course.controller.Twist` (``None`` when none arrived this frame)
and returns the Twist the wheels may have:

1. **clamp** — the command's ``linear_x`` to ``[-max_linear, max_linear]`` m/s and ``angular_z``
   to ``[-max_angular, max_angular]`` rad/s; a non-finite command is rejected (counts as none);
2. **watchdog** — if the last fresh command is more than ``timeout`` seconds old (a stalled
   detector, a frozen camera, a dead node), the target becomes a stop, like ``cmd_vel_timeout``
   in ros2_control's diff-drive controller;
3. **acceleration limit** — the output moves towards the (clamped or watchdog) target by at most
   ``max_linear_accel * dt`` and ``max_angular_accel * dt`` per step, ``dt`` being the time since
   the previous step (0 on the first step after construction or :meth:`reset`, which therefore
   returns the rest state): no jump from 0 to 0.2 m/s in one frame, and a watchdog stop is a ramp;
4. **e-stop** — after :meth:`estop` every step returns zero at once (no ramp: an emergency stop
   cuts the motors) until :meth:`reset`, which returns the layer to its freshly built state:
   at rest, waiting for a new command.

Every output satisfies ``|linear_x| <= max_linear``, ``|angular_z| <= max_angular`` and, between
consecutive steps without an e-stop, ``|change| <= accel * dt`` on each axis.

Events are logged on the ``q1course.safety`` logger: the watchdog tripping and recovering
(WARNING / INFO), e-stop and reset (ERROR / INFO), rejected commands (WARNING) and clamped ones
(DEBUG).
"""

import logging
import math

from q1course._checks import real_number
from q1course.controller import Twist

_log = logging.getLogger(__name__)
_log.addHandler(logging.NullHandler())  # silent unless the application configures logging


def _toward(current, target, step):
    """``current`` moved towards ``target`` by at most ``step``."""
    return current + min(max(target - current, -step), step)


def _clamp(value, limit):
    return min(max(value, -limit), limit)


class SafetyLayer:
    """Limits, watchdog and emergency stop for velocity commands (see the module docstring).

    Parameters
    ----------
    max_linear : float
        Largest ``|linear_x|`` in m/s, > 0 (default 0.2, the article's fastest command).
    max_angular : float
        Largest ``|angular_z|`` in rad/s, > 0 (default 1.0, the article's clamp).
    max_linear_accel : float
        Largest change of ``linear_x`` per second, m/s², > 0 (default 0.5: 0 to 0.2 m/s in 0.4 s).
    max_angular_accel : float
        Largest change of ``angular_z`` per second, rad/s², > 0 (default 10: 0 to 1 rad/s in 0.1 s,
        three frames, fast enough not to slow the steering loop).
    timeout : float
        Seconds without a fresh command after which the layer ramps to a stop, > 0 (default 0.5,
        ros2_control's ``cmd_vel_timeout``).

    Attributes
    ----------
    stopped : bool
        The e-stop is latched.
    timed_out : bool
        The watchdog is holding the robot (no fresh command for more than ``timeout`` s).
    """

    def __init__(
        self,
        max_linear=0.2,
        max_angular=1.0,
        max_linear_accel=0.5,
        max_angular_accel=10.0,
        timeout=0.5,
    ):
        self.max_linear = real_number("max_linear", max_linear, minimum=0, strict=True)
        self.max_angular = real_number("max_angular", max_angular, minimum=0, strict=True)
        self.max_linear_accel = real_number(
            "max_linear_accel", max_linear_accel, minimum=0, strict=True
        )
        self.max_angular_accel = real_number(
            "max_angular_accel", max_angular_accel, minimum=0, strict=True
        )
        self.timeout = real_number("timeout", timeout, minimum=0, strict=True)
        self.reset()

    def reset(self):
        """Release the e-stop and start again: at rest, no command, waiting for a fresh one."""
        if getattr(self, "stopped", False):
            _log.info("e-stop released: waiting for a fresh command")
        self.stopped = False
        self.timed_out = False
        self._output = Twist(0.0, 0.0)
        self._target = Twist(0.0, 0.0)
        self._last_step = None  # time of the previous step, s
        self._last_command = None  # time of the last fresh command, s

    def estop(self):
        """Latch the emergency stop: every step returns zero until :meth:`reset`."""
        if not self.stopped:
            _log.error("EMERGENCY STOP: motors held at zero until reset()")
        self.stopped = True
        self._output = Twist(0.0, 0.0)

    def step(self, command, t):
        """The Twist the wheels get this frame.

        Parameters
        ----------
        command : Twist or None
            The controller's command if a fresh one arrived this frame, else ``None``.
        t : float
            Time now in seconds, never earlier than the previous step's.

        Returns
        -------
        Twist
        """
        t = real_number("t", t)
        if self._last_step is not None and t < self._last_step:
            raise ValueError(f"t must not go back in time: got {t!r} s after {self._last_step!r} s")
        fresh = None if command is None else self._read(command)
        dt = 0.0 if self._last_step is None else t - self._last_step
        self._last_step = t
        if fresh is not None:
            self._accept(fresh, t)
        if self.stopped:
            return self._output
        stale = self._last_command is None or t - self._last_command > self.timeout
        if stale and not self.timed_out and self._last_command is not None:
            _log.warning(
                "watchdog: no command for %.2f s (timeout %.2f s): ramping to a stop",
                t - self._last_command,
                self.timeout,
            )
        self.timed_out = stale and self._last_command is not None
        target = Twist(0.0, 0.0) if stale else self._target
        self._output = Twist(
            _toward(self._output.linear_x, target.linear_x, self.max_linear_accel * dt),
            _toward(self._output.angular_z, target.angular_z, self.max_angular_accel * dt),
        )
        return self._output

    @staticmethod
    def _read(command):
        """``(v, w)`` of a command, or None for a non-finite one (rejected, counts as none)."""
        try:
            v, w = float(command.linear_x), float(command.angular_z)
        except (AttributeError, TypeError, ValueError):
            raise TypeError(
                f"command must be a Twist (linear_x m/s, angular_z rad/s) or None, got {command!r}"
            ) from None
        if not (math.isfinite(v) and math.isfinite(w)):
            _log.warning("rejected a non-finite command linear_x=%r, angular_z=%r", v, w)
            return None
        return v, w

    def _accept(self, command, t):
        v, w = command
        if self.timed_out:
            _log.info("watchdog: commands again after %.2f s", t - self._last_command)
        self._target = Twist(_clamp(v, self.max_linear), _clamp(w, self.max_angular))
        if self._target != Twist(v, w):
            _log.debug(
                "clamped linear_x=%.3f, angular_z=%.3f to %.3f, %.3f",
                v,
                w,
                self._target.linear_x,
                self._target.angular_z,
            )
        self._last_command = t
