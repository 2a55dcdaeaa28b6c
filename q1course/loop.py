"""The closed loop on the simulated robot, one row per camera frame: :func:`follow` and its
:class:`Episode`.

The article's ROS 2 graph with MuJoCo in Gazebo's place::

    World.render() -> detector -> Target | None -> controller -> Twist | None
        [-> safety -> Twist] -> wheel_speeds -> World.set_wheel_speeds() -> World.step()

Frame ``k`` is taken at ``t_0 + k / camera_hz`` (simulated seconds); detector and controller
take no simulated time; the command reaches the wheels ``latency_frames`` later (fractions
allowed), the model of :func:`q1course.analysis.sampled_heading_loop`. Lesson 4 explains it.
"""

import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field, fields

import numpy as np

from q1course import sim, vision
from q1course._checks import detection, function, instance_of, integer, real_number
from q1course.controller import Twist, article_controller
from q1course.kinematics import body_twist as body_twist  # public here too: lessons use loop.*
from q1course.kinematics import wheel_speeds

TOUCH_DISTANCE = 0.13
"""Robot-centre to ball-centre distance (metres) counted as touching the ball: the chassis reaches
0.08 m ahead of the axle, the ball's radius is 0.04 m, plus 1 cm."""

_PER_TICK = (
    "time",
    "robot_x",
    "robot_y",
    "robot_yaw",
    "ball_x",
    "ball_y",
    "distance",
    "bearing",
    "target_x",
    "target_y",
    "target_area",
    "linear_x",
    "angular_z",
    "wheel_left",
    "wheel_right",
)
_STAGES = ("render", "detect", "control", "physics", "record", "bookkeeping")


# --- the episode record ----------------------------------------------------------------------
@dataclass(eq=False)
class Episode:
    """One run of the loop, one array entry per camera frame (all arrays the same length).

    Attributes
    ----------
    time : ndarray
        Simulated time of each frame in seconds (the world's clock).
    robot_x, robot_y, robot_yaw : ndarray
        True robot pose when the frame was taken: metres, metres, radians (CCW from +x).
    ball_x, ball_y : ndarray
        True ball centre in metres.
    distance : ndarray
        True robot-centre to ball-centre distance in metres.
    bearing : ndarray
        True angle of the ball from the camera's optical axis in radians (positive left).
    target_x, target_y, target_area : ndarray
        What the detector returned: centroid in pixels and blob area in pixels (``NaN`` when it
        returned ``None``; area ``NaN`` too when the detector's target has no ``area``).
    linear_x, angular_z : ndarray
        The command sent from this frame, m/s and rad/s: the controller's (the held one when it
        returned ``None``), or the safety layer's output when there is one. With
        ``latency_frames > 0`` it reaches the wheels later.
    wheel_left, wheel_right : ndarray
        Wheel speeds in rad/s on the motors just before the next frame (after the latency and
        the wheel speed limit).
    scenario : str, seed : int or None
        The world's scenario and seed.
    camera_hz : float, latency_frames : float
        The loop's frame rate (frames/s) and command latency (frames).
    image_width, image_height : int
        Camera image size in pixels.
    touch_distance : float
        Distance (metres) counted as reaching the ball, :data:`TOUCH_DISTANCE`.
    fx : float
        The camera's focal length in pixels (to turn pixel errors into angles).
    camera_frames, top_frames : ndarray or None
        With ``record=True``: the robot camera with the detection drawn ``(N, h, w, 3)`` and the
        top-down view with the paths drawn ``(N, s, s, 3)``, uint8 BGR, at ``frame_times``.
    frame_times : ndarray or None
        Simulated times (s) of the recorded frames.
    stage_seconds : dict
        Wall-clock seconds per stage: ``render``, ``detect``, ``control`` (controller and
        safety), ``physics``, ``record`` (recording and ``on_frame``), ``bookkeeping``.
        Machine-dependent, so not part of the episode's result.
    """

    time: np.ndarray
    robot_x: np.ndarray
    robot_y: np.ndarray
    robot_yaw: np.ndarray
    ball_x: np.ndarray
    ball_y: np.ndarray
    distance: np.ndarray
    bearing: np.ndarray
    target_x: np.ndarray
    target_y: np.ndarray
    target_area: np.ndarray
    linear_x: np.ndarray
    angular_z: np.ndarray
    wheel_left: np.ndarray
    wheel_right: np.ndarray
    scenario: str = "static"
    seed: int = None
    camera_hz: float = 30.0
    latency_frames: float = 0.0
    image_width: int = 640
    image_height: int = 480
    touch_distance: float = TOUCH_DISTANCE
    fx: float = math.nan
    camera_frames: np.ndarray = None
    top_frames: np.ndarray = None
    frame_times: np.ndarray = None
    stage_seconds: dict = field(default_factory=dict)

    def __post_init__(self):
        lengths = set()
        for name in _PER_TICK:
            value = np.asarray(getattr(self, name), dtype=float)
            if value.ndim != 1:
                raise ValueError(
                    f"Episode.{name} must be a 1-D array (one value per frame), "
                    f"got shape {value.shape}"
                )
            setattr(self, name, value)
            lengths.add(len(value))
        if len(lengths) != 1:
            raise ValueError(
                f"Episode arrays must all have the same length, got lengths {sorted(lengths)}"
            )

    # --- summary -----------------------------------------------------------------------------
    @property
    def frames(self):
        """Number of camera frames in the episode."""
        return len(self.time)

    @property
    def duration(self):
        """Simulated seconds covered: frames times the frame period."""
        return self.frames / self.camera_hz

    @property
    def lost(self):
        """Boolean per frame: the detector returned nothing."""
        return np.isnan(self.target_x)

    @property
    def frames_lost(self):
        """Number of frames in which the detector found no target."""
        return int(np.count_nonzero(self.lost))

    @property
    def reached(self):
        """Whether the robot touched the ball (``distance <= touch_distance``) in any frame."""
        return bool(np.any(self.distance <= self.touch_distance))

    @property
    def reach_index(self):
        """Index of the first frame touching the ball, or ``None``."""
        hits = np.flatnonzero(self.distance <= self.touch_distance)
        return int(hits[0]) if len(hits) else None

    @property
    def time_to_reach(self):
        """Seconds from the first frame to the first frame touching the ball (``NaN`` if never)."""
        index = self.reach_index
        return math.nan if index is None else float(self.time[index] - self.time[0])

    @property
    def pixel_error(self):
        """The article's error ``image_width / 2 - target_x``, pixels per frame (NaN when lost)."""
        return self.image_width / 2 - self.target_x

    @property
    def heading_error(self):
        """The pixel error as an angle, ``arctan(pixel_error / fx)``, radians (NaN when lost)."""
        return np.arctan(self.pixel_error / self.fx)

    def summary(self):
        """The episode's result as a dict of plain Python values (times in s, distances in m)."""
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "frames": self.frames,
            "reached": self.reached,
            "time_to_reach": self.time_to_reach,
            "frames_lost": self.frames_lost,
            "start_distance": float(self.distance[0]) if self.frames else math.nan,
            "min_distance": float(self.distance.min()) if self.frames else math.nan,
            "final_distance": float(self.distance[-1]) if self.frames else math.nan,
        }

    def summary_text(self):
        """The summary as a few human-readable lines."""
        s = self.summary()
        reach = (
            f"reached the ball after {s['time_to_reach']:.2f} s"
            if s["reached"]
            else "did not reach the ball"
        )
        return (
            f"scenario {s['scenario']}, seed {s['seed']}: {reach}\n"
            f"  {s['frames']} frames at {self.camera_hz:g} Hz ({self.duration:.1f} s), "
            f"target lost in {s['frames_lost']} "
            f"({100 * s['frames_lost'] / max(s['frames'], 1):.0f}%)\n"
            f"  distance: start {s['start_distance']:.2f} m, closest {s['min_distance']:.2f} m, "
            f"end {s['final_distance']:.2f} m"
        )

    def same_as(self, other):
        """True when ``other`` holds the same per-frame arrays and settings (stage times aside)."""
        if not isinstance(other, Episode):
            return False
        for f in fields(self):
            if f.name == "stage_seconds":
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if (
                    a is None
                    or b is None
                    or not np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
                ):
                    return False
            elif a != b and not (
                isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
            ):
                return False
        return True

    def video_frames(self):
        """Recorded frames as one RGB video: robot camera (left) beside the top-down view (right).

        Returns
        -------
        ndarray, (N, h, w_camera + w_top, 3) uint8, RGB
        """
        if self.camera_frames is None:
            raise ValueError("this episode has no recorded frames: run follow(..., record=True)")
        joined = np.concatenate([self.camera_frames, self.top_frames], axis=2)
        return np.ascontiguousarray(joined[..., ::-1])


# --- the loop --------------------------------------------------------------------------------
def _checked_twist(twist, source):
    try:
        v, w = float(twist.linear_x), float(twist.angular_z)
    except (AttributeError, TypeError, ValueError):
        raise TypeError(
            f"{source} must return a Twist (linear_x m/s, angular_z rad/s), got {twist!r}"
        ) from None
    if not (math.isfinite(v) and math.isfinite(w)):
        raise ValueError(f"{source} returned a non-finite command linear_x={v}, angular_z={w}")
    return Twist(v, w)


class _Stopwatch:
    """Wall-clock seconds per stage of the loop, added up over the frames."""

    def __init__(self):
        self.seconds = dict.fromkeys(_STAGES, 0.0)
        self._last = time.perf_counter()

    def lap(self, stage):
        """Charge the time since the previous lap to ``stage``."""
        now = time.perf_counter()
        self.seconds[stage] += now - self._last
        self._last = now


class _Wheels:
    """Commands on their way to the motors, ``latency_frames`` late, and the physics clock.

    The clock counts whole physics steps: frame ``k`` is taken at step ``round(k * per_frame)``
    and its command arrives at step ``round((k + latency) * per_frame)``, so frames stay
    ``1 / camera_hz`` apart on average (16 or 17 steps at 30 Hz) and fractional latencies are
    exact.
    """

    def __init__(self, world, camera_hz, latency_frames):
        self.world = world
        self.per_frame = 1.0 / (camera_hz * world.timestep)
        self.latency = latency_frames
        self.pending = deque()  # (step at which it reaches the wheels, Twist)
        self.speeds = (0.0, 0.0)  # at rest until the first command arrives
        self.steps = 0

    def send(self, k, twist):
        """Queue frame ``k``'s command."""
        self.pending.append((round((k + self.latency) * self.per_frame), twist))

    def run_to_frame(self, k):
        """Step the physics to frame ``k``, applying the commands that arrive on the way."""
        world = self.world
        next_frame = max(self.steps + 1, round(k * self.per_frame))
        while self.pending and self.pending[0][0] < next_frame:
            when, twist = self.pending.popleft()
            if when > self.steps:
                world.step((when - self.steps) * world.timestep)
                self.steps = when
            self.speeds = world.set_wheel_speeds(
                *wheel_speeds(twist, world.wheel_radius, world.track_width, world.max_wheel_speed)
            )
        world.step((next_frame - self.steps) * world.timestep)
        self.steps = next_frame


def _row(world, target, command):
    pose, ball = world.robot_pose(), world.ball_position()
    seen = target is not None
    return {
        "time": world.time,
        "robot_x": pose.x,
        "robot_y": pose.y,
        "robot_yaw": pose.yaw,
        "ball_x": ball[0],
        "ball_y": ball[1],
        "distance": math.hypot(ball[0] - pose.x, ball[1] - pose.y),
        "bearing": world.ball_bearing(),
        "target_x": float(target.x) if seen else math.nan,
        "target_y": float(target.y) if seen else math.nan,
        "target_area": float(getattr(target, "area", math.nan)) if seen else math.nan,
        "linear_x": command.linear_x,
        "angular_z": command.angular_z,
    }


def _check_parts(world, detector, controller, safety, on_frame):
    function("detector", detector, "bgr -> Target | None")
    function("controller", controller, "Target | None -> Twist | None")
    width = getattr(controller, "image_width", None)
    if width is not None and width != world.width:
        raise ValueError(
            f"controller.image_width is {width} px but the world's images are {world.width} px "
            f"wide: build the controller with image_width={world.width} (and scale kp by "
            f"{width}/{world.width})"
        )
    if safety is not None and not callable(getattr(safety, "step", None)):
        raise TypeError(f"safety must have a step(command, t) -> Twist method, got {safety!r}")
    if on_frame is not None:
        function("on_frame", on_frame, "(t, image, target, command)")


def _check_timing(world, duration, camera_hz, latency_frames, record_fps, record_width):
    """``duration`` (s), ``camera_hz``, ``latency_frames`` as floats, once checked."""
    duration = real_number("duration", duration, minimum=0, strict=True)
    camera_hz = real_number("camera_hz", camera_hz, minimum=0, strict=True)
    if camera_hz > 1 / world.timestep:
        raise ValueError(
            f"camera_hz must be at most the physics rate {1 / world.timestep:g} Hz, "
            f"got {camera_hz!r}"
        )
    real_number("record_fps", record_fps, minimum=0, strict=True)
    integer("record_width", record_width, minimum=16, maximum=1280)
    return duration, camera_hz, real_number("latency_frames", latency_frames, minimum=0)


def follow(
    world,
    detector=vision.find_target,
    controller=None,
    duration=20.0,
    camera_hz=30.0,
    latency_frames=0,
    record=False,
    *,
    stop_when_reached=False,
    record_fps=15.0,
    record_width=320,
    progress=False,
    safety=None,
    on_frame=None,
):
    """Run the camera -> detector -> controller -> wheels loop on ``world``, from its current
    state, and record it.

    Parameters
    ----------
    world : sim.World
        The simulated arena; its clock advances.
    detector : callable
        ``bgr image (H, W, 3) uint8 -> Target | None`` (anything with ``.x``, ``.y`` in pixels);
        default :func:`q1course.vision.find_target`.
    controller : callable or None
        ``Target | None -> Twist | None``; ``None`` (nothing published) keeps the last command
        on the wheels, like a driver without a command timeout.
        Default :func:`~q1course.controller.article_controller` for the world's camera. Its
        ``reset()``, if any, is called first; its ``image_width``, if any, must be the world's.
    duration : float
        Simulated seconds to run, > 0.
    camera_hz : float
        Camera frames (and commands) per second, > 0, at most the physics rate.
    latency_frames : float
        Frames from taking an image to applying its command, >= 0 (fractions allowed).
    record : bool
        Keep video frames (camera with detection, top-down view) at ``record_fps``.
    stop_when_reached : bool
        End at the first frame touching the ball (default: run the whole duration).
    record_fps : float
        Recorded frames per second (at most ``camera_hz`` are recorded).
    record_width : int
        Width in pixels of the recorded camera frames, 16..1280 (rounded down to even).
    progress : bool
        Show a tqdm progress bar on stderr (for the command line).
    safety : object or None
        Has ``step(command, t) -> Twist``: ``command`` is the controller's Twist this frame or
        None when it published nothing, ``t`` is ``world.time`` (s). Its output is what goes to
        the wheels and into the Episode's ``linear_x`` / ``angular_z``. Its ``reset()``, if
        any, is called first.
    on_frame : callable or None
        ``on_frame(t, image, target, command)`` once per frame after the command is decided:
        ``t`` = ``world.time`` at capture (s), ``image`` the BGR frame (not a copy),
        ``target`` the detection or None, ``command`` the Twist sent. Its return is ignored.

    Returns
    -------
    Episode
    """
    instance_of("world", world, sim.World, "a q1course.sim.World")
    if controller is None:
        controller = article_controller(world.intrinsics)
    _check_parts(world, detector, controller, safety, on_frame)
    duration, camera_hz, latency_frames = _check_timing(
        world, duration, camera_hz, latency_frames, record_fps, record_width
    )
    observers = [] if on_frame is None else [on_frame]
    if record:
        from q1course.replay import Recorder  # not at the top: replay imports this module

        recorder = Recorder(world, every=max(1, round(camera_hz / record_fps)), width=record_width)
        observers.insert(0, recorder)
    for part in (controller, safety):
        if hasattr(part, "reset"):
            part.reset()

    n = int(round(duration * camera_hz))
    rows = {name: np.full(n, np.nan) for name in _PER_TICK}
    wheels = _Wheels(world, camera_hz, latency_frames)
    command = Twist(0.0, 0.0)  # the controller's last published command
    bar = _progress_bar(world, n) if progress else None
    watch = _Stopwatch()
    frames = n
    try:
        for k in range(n):
            image = world.render()
            watch.lap("render")
            target = detection(detector(image))
            watch.lap("detect")
            published = controller(target)
            if published is not None:
                command = published = _checked_twist(published, "controller")
            if safety is not None:
                command = _checked_twist(safety.step(published, world.time), "safety.step")
            wheels.send(k, command)
            watch.lap("control")
            for name, value in _row(world, target, command).items():
                rows[name][k] = value
            watch.lap("bookkeeping")
            for observer in observers:
                observer(world.time, image, target, command)
            watch.lap("record")
            reached = rows["distance"][k] <= TOUCH_DISTANCE
            wheels.run_to_frame(k + 1)
            rows["wheel_left"][k], rows["wheel_right"][k] = wheels.speeds
            watch.lap("physics")
            if bar is not None:
                bar.update(1)
            if stop_when_reached and reached:
                frames = k + 1
                break
    finally:
        if bar is not None:
            bar.close()
    return Episode(
        **{name: values[:frames] for name, values in rows.items()},
        scenario=world.scenario,
        seed=world.seed,
        camera_hz=camera_hz,
        latency_frames=latency_frames,
        image_width=world.width,
        image_height=world.height,
        fx=world.intrinsics.fx,
        stage_seconds=watch.seconds,
        **(recorder.frames() if record else {}),
    )


def _progress_bar(world, frames):
    from tqdm import tqdm  # only the command line shows one

    return tqdm(
        total=frames, unit="frame", desc=f"{world.scenario} seed {world.seed}", file=sys.stderr
    )
