"""Faults injected on purpose: what goes wrong on a robot, reproduced in the simulator.

Lesson 8 breaks the loop in known ways and watches what the safety layer and the checks of
:mod:`q1course.troubleshoot` make of it. Every fault wraps a stage (or edits a copy of the
world's model); :func:`q1course.loop.follow` itself is never changed:

* :class:`Silence` — from ``start`` for ``duration`` seconds no command is published. With ROS
  semantics that is what a frozen camera (no new images, so no detection, so no command) or a
  dead detector node (``duration=inf``) looks like downstream: silence on ``/cmd_vel``.
* :class:`Miswired` — the controller computes and logs its commands but publishes them on a topic
  nothing subscribes to (a misspelt topic name): the robot never moves.
* :class:`EStopAt` — someone presses the emergency stop at time ``at``.
* :func:`break_model` — the Q1's MuJoCo model with one thing wrong that MuJoCo still loads:
  near-zero wheel inertia, too large a timestep, or motors too weak / limited.
"""

import logging

from q1course._checks import real_number

_log = logging.getLogger(__name__)
_log.addHandler(logging.NullHandler())  # silent unless the application configures logging

BROKEN_MODELS = ("tiny_wheel_inertia", "large_timestep", "wheel_speed_limit")
"""What :func:`break_model` can break."""


class Silence:
    """``controller``, but publishing nothing (``None``) in ``[start, start + duration)`` seconds.

    Parameters
    ----------
    controller : callable
        ``Target | None -> Twist | None``.
    start, duration : float
        When the silence begins (seconds from the start of the run, >= 0) and how long it lasts
        (seconds, > 0; ``math.inf``: it never comes back, a dead node).
    camera_hz : float
        The loop's frame rate (frames/s), to turn frames into seconds.
    what : str
        What is silent, for the log (e.g. ``"camera frozen"``, ``"detector died"``).
    """

    def __init__(self, controller, start, duration, camera_hz=30.0, what="no messages"):
        if not callable(controller):
            raise TypeError(
                f"controller must be callable Target | None -> Twist, got {controller!r}"
            )
        self.controller = controller
        self.start = real_number("start", start, minimum=0)
        self.duration = real_number("duration", duration, minimum=0, strict=True, allow_inf=True)
        self.camera_hz = real_number("camera_hz", camera_hz, minimum=0, strict=True)
        self.what = what
        self.image_width = getattr(controller, "image_width", None)
        self.reset()

    def reset(self):
        """Start counting frames again (and reset the wrapped controller)."""
        self._frame = 0
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def __call__(self, target):
        t = self._frame / self.camera_hz
        self._frame += 1
        if self.start <= t < self.start + self.duration:
            if t - self.start < 0.5 / self.camera_hz:
                _log.warning("fault injected at t = %.2f s: %s", t, self.what)
            return None
        return self.controller(target)


class Miswired:
    """``controller`` publishing on ``topic`` instead of ``/cmd_vel``: nothing reaches the wheels.

    Each command is computed (and logged at DEBUG, like the article's controller logs its
    commands) and then lost, so the loop sees no message at all.
    """

    def __init__(self, controller, topic="/cmd_vel_raw"):
        if not callable(controller):
            raise TypeError(
                f"controller must be callable Target | None -> Twist, got {controller!r}"
            )
        self.controller, self.topic = controller, str(topic)
        self.image_width = getattr(controller, "image_width", None)
        self.published = 0

    def reset(self):
        """Count again from zero (and reset the wrapped controller)."""
        self.published = 0
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def __call__(self, target):
        command = self.controller(target)
        if command is not None:
            self.published += 1
            _log.debug("published %s on %s", command, self.topic)
        # Returning nothing: no message reaches /cmd_vel.


class EStopAt:
    """A safety layer whose emergency stop is pressed at time ``at`` (seconds of world time)."""

    def __init__(self, layer, at):
        if not callable(getattr(layer, "estop", None)):
            raise TypeError(f"layer must be a SafetyLayer (with estop()), got {layer!r}")
        self.layer = layer
        self.at = real_number("at", at, minimum=0)
        self._start = None

    def reset(self):
        """Release the layer (a new run starts un-stopped) and arm the button again."""
        self.layer.reset()
        self._start = None

    def step(self, command, t):
        if self._start is None:
            self._start = t
        if t - self._start >= self.at and not self.layer.stopped:
            self.layer.estop()
        return self.layer.step(command, t)


def break_model(world, what):
    """Break ``world``'s MuJoCo model in place in one way (see :data:`BROKEN_MODELS`), and reset it.

    * ``"tiny_wheel_inertia"`` — the wheels' inertia 1e-9 kg m² and their joints' armature 0
      (MuJoCo refuses exactly zero for a moving body, but loads this);
    * ``"large_timestep"`` — a 33 ms physics step instead of 2 ms (one step per camera frame);
    * ``"wheel_speed_limit"`` — the motors accept at most 0.1 rad/s instead of 10.

    Parameters
    ----------
    world : sim.World
        Its model is edited (a World of its own, not one used for anything else).
    what : str
        One of :data:`BROKEN_MODELS`.

    Returns
    -------
    sim.World
        The same world, reset to its seed's start.
    """
    import mujoco

    if what not in BROKEN_MODELS:
        raise ValueError(f"what must be one of {BROKEN_MODELS}, got {what!r}")
    model = world.model
    wheels = ("left_wheel", "right_wheel")
    if what == "tiny_wheel_inertia":
        for name in wheels:
            model.body_inertia[model.body(name).id] = 1e-9
            model.dof_armature[model.joint(f"{name}_joint").dofadr[0]] = 0.0
    elif what == "large_timestep":
        model.opt.timestep = 1 / 30
    else:
        for name in wheels:
            model.actuator_ctrlrange[model.actuator(f"{name}_motor").id] = (-0.1, 0.1)
    mujoco.mj_setConst(model, world.data)  # the constants derived from masses and inertias
    world.reset()
    _log.info("model broken on purpose: %s", what)
    return world
