"""The closed loop: camera -> detector -> controller -> wheels -> physics, frame after frame.

This is the article's ROS 2 graph with MuJoCo in Gazebo's place::

    /camera/image_raw --> color_detector --> /target_position --> simple_controller --> /cmd_vel
      World.render()     detector(bgr)        Target | None        controller(target)     Twist
                                                                                            |
      World.step()  <-- World.set_wheel_speeds()  <-- wheel_speeds() (differential drive) <-+

:func:`follow` runs it on a :class:`~q1course.sim.World` and returns an :class:`Episode`: one row
per camera frame (what the robot saw, what it commanded, where robot and ball really were) and
a summary (did it reach the ball, how fast, how many frames without a target).

Timing. At each camera tick ``t_k = t_0 + k / camera_hz`` the camera image is rendered, the
detector and controller run (taking no simulated time), the command is converted to wheel speeds
and the physics is stepped to the next tick. ``latency_frames = d`` applies the command computed
from frame ``k`` at time ``t_k + d / camera_hz`` (until then the previous command stays on the
wheels; before the first command arrives the wheels are at rest), exactly the model of
:func:`q1course.analysis.sampled_heading_loop` with ``delay_frames = d`` (fractions too).

ROS semantics kept: a controller that returns ``None`` publishes nothing, so the robot keeps its
last command (the article's behaviour when no target arrives). The course's
:class:`~q1course.controller.PController` returns a command for ``None`` too (search or stop).

Stopping. The episode runs for the whole ``duration`` by default, because the article's
controller never stops: at the ball it keeps pushing it (lesson 4 shows this and fixes it in the
controller with ``stop_area``). ``stop_when_reached=True`` ends the *simulation* at the first
frame that touches the ball, which saves time when only "did it get there, how fast" matters.

Built on this module, never imported by it: :mod:`q1course.experiments` (lesson 4's
measurements: step response, decay rate, success over seeds) and :mod:`q1course.replay` (video,
plot and the ``q1course follow`` command).
"""

import math
import sys
import time as _time
from collections import deque
from dataclasses import dataclass, field, fields

import cv2
import numpy as np

from q1course import sim, vision
from q1course._checks import real_number
from q1course.controller import Twist, article_controller

TOUCH_DISTANCE = 0.13
"""Robot-centre to ball-centre distance (metres) counted as touching the ball.

The chassis reaches 0.08 m ahead of the wheel axle (the robot's centre) and the ball's radius is
0.04 m, so a head-on touch is at 0.12 m; 1 cm more tolerates the ball rolling off the bumper.
"""

_PER_TICK = ("time", "robot_x", "robot_y", "robot_yaw", "ball_x", "ball_y", "distance", "bearing",
             "target_x", "target_y", "target_area", "linear_x", "angular_z", "wheel_left", "wheel_right")


# --- differential-drive kinematics -----------------------------------------------------------
def _finite(name, value):
    return real_number(name, value)


def _positive(name, value, allow_inf=False):
    return real_number(name, value, minimum=0, strict=True, allow_inf=allow_inf)


def wheel_speeds(twist, wheel_radius, track_width, max_wheel_speed=math.inf):
    """Wheel speeds that drive a differential-drive base at ``twist``.

    ``left = (v - w * b / 2) / r`` and ``right = (v + w * b / 2) / r``. If either exceeds
    ``max_wheel_speed`` both are scaled down by the same factor, which keeps the path's
    curvature ``w / v`` (the robot still turns onto the same arc, only slower) — clipping each
    wheel separately would change the direction of travel.

    Parameters
    ----------
    twist : Twist
        ``linear_x`` (m/s, forward) and ``angular_z`` (rad/s, positive turns left).
    wheel_radius : float
        Wheel radius ``r`` in metres, > 0.
    track_width : float
        Distance ``b`` between the wheel contact points in metres, > 0.
    max_wheel_speed : float
        Largest wheel speed in rad/s, > 0 (default: no limit).

    Returns
    -------
    (float, float)
        ``(left, right)`` wheel speeds in rad/s, positive rolls the robot forward.
    """
    if not (hasattr(twist, "linear_x") and hasattr(twist, "angular_z")):
        raise TypeError(f"twist must be a Twist (with linear_x in m/s and angular_z in rad/s), got {twist!r}")
    v = _finite("twist.linear_x", twist.linear_x)
    w = _finite("twist.angular_z", twist.angular_z)
    r = _positive("wheel_radius", wheel_radius)
    b = _positive("track_width", track_width)
    limit = _positive("max_wheel_speed", max_wheel_speed, allow_inf=True)
    left, right = (v - w * b / 2) / r, (v + w * b / 2) / r
    largest = max(abs(left), abs(right))
    if largest > limit:
        left, right = left * limit / largest, right * limit / largest
    return left, right


def body_twist(left, right, wheel_radius, track_width):
    """The Twist that wheel speeds ``left``, ``right`` (rad/s) produce: the inverse of :func:`wheel_speeds`.

    ``linear_x = r * (left + right) / 2`` (m/s), ``angular_z = r * (right - left) / b`` (rad/s).
    """
    left, right = _finite("left", left), _finite("right", right)
    r = _positive("wheel_radius", wheel_radius)
    b = _positive("track_width", track_width)
    return Twist(linear_x=r * (left + right) / 2, angular_z=r * (right - left) / b)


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
        The command computed from this frame, m/s and rad/s (the held one when the controller
        returned ``None``). With ``latency_frames > 0`` it reaches the wheels later.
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
        Wall-clock seconds spent per stage (``render``, ``detect``, ``control``, ``physics``,
        ``record``, ``bookkeeping``) — machine-dependent, so not part of the episode's result.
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
                raise ValueError(f"Episode.{name} must be a 1-D array (one value per frame), got shape {value.shape}")
            setattr(self, name, value)
            lengths.add(len(value))
        if len(lengths) != 1:
            raise ValueError(f"Episode arrays must all have the same length, got lengths {sorted(lengths)}")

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
        """The article's error ``image_width / 2 - target_x`` in pixels per frame (``NaN`` when lost)."""
        return self.image_width / 2 - self.target_x

    @property
    def heading_error(self):
        """The pixel error as an angle, ``arctan(pixel_error / fx)`` in radians (``NaN`` when lost)."""
        return np.arctan(self.pixel_error / self.fx)

    def summary(self):
        """The episode's result as a dict of plain Python values (times in s, distances in m)."""
        return {
            "scenario": self.scenario, "seed": self.seed, "frames": self.frames,
            "reached": self.reached, "time_to_reach": self.time_to_reach, "frames_lost": self.frames_lost,
            "start_distance": float(self.distance[0]) if self.frames else math.nan,
            "min_distance": float(self.distance.min()) if self.frames else math.nan,
            "final_distance": float(self.distance[-1]) if self.frames else math.nan,
        }

    def summary_text(self):
        """The summary as a few human-readable lines."""
        s = self.summary()
        reach = f"reached the ball after {s['time_to_reach']:.2f} s" if s["reached"] else "did not reach the ball"
        return (f"scenario {s['scenario']}, seed {s['seed']}: {reach}\n"
                f"  {s['frames']} frames at {self.camera_hz:g} Hz ({self.duration:.1f} s), "
                f"target lost in {s['frames_lost']} ({100 * s['frames_lost'] / max(s['frames'], 1):.0f}%)\n"
                f"  distance: start {s['start_distance']:.2f} m, closest {s['min_distance']:.2f} m, "
                f"end {s['final_distance']:.2f} m")

    def same_as(self, other):
        """True when ``other`` holds exactly the same per-frame arrays and settings (stage times aside)."""
        if not isinstance(other, Episode):
            return False
        for f in fields(self):
            if f.name == "stage_seconds":
                continue
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                    return False
            elif a != b and not (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)):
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
def _check_target(target):
    if target is None:
        return None
    try:
        x, y = float(target.x), float(target.y)
    except (AttributeError, TypeError, ValueError):
        raise TypeError(f"detector must return a Target (with .x, .y in pixels) or None, got {target!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"detector returned a target at non-finite pixels ({x}, {y}); return None for no target")
    return target


def _check_twist(twist):
    try:
        v, w = float(twist.linear_x), float(twist.angular_z)
    except (AttributeError, TypeError, ValueError):
        raise TypeError(f"controller must return a Twist (linear_x m/s, angular_z rad/s) or None, "
                        f"got {twist!r}") from None
    if not (math.isfinite(v) and math.isfinite(w)):
        raise ValueError(f"controller returned a non-finite command linear_x={v}, angular_z={w}")
    return Twist(v, w)


class _TopView:
    """Draws the robot's and the ball's paths on the arena's top camera image."""

    def __init__(self, world, size):
        camera = world.model.camera("top")
        self.size = size
        self.height = float(world.data.cam_xpos[camera.id][2])
        self.origin = world.data.cam_xpos[camera.id][:2].copy()
        self.focal = (size / 2) / math.tan(math.radians(float(world.model.cam_fovy[camera.id])) / 2)
        self.robot, self.ball = [], []

    def pixel(self, x, y, z=0.03):
        # The top camera looks straight down with image right = +x and image up = +y.
        scale = self.focal / (self.height - z)
        center = (self.size - 1) / 2
        return (int(round(center + scale * (x - self.origin[0]))), int(round(center - scale * (y - self.origin[1]))))

    def draw(self, image, pose, ball):
        self.robot.append(self.pixel(pose.x, pose.y))
        self.ball.append(self.pixel(ball[0], ball[1]))
        canvas = image.copy()
        thickness = max(1, self.size // 200)
        for path, colour in ((self.ball, (60, 60, 220)), (self.robot, (200, 120, 30))):
            if len(path) > 1:
                cv2.polylines(canvas, [np.array(path, np.int32)], False, colour, thickness, cv2.LINE_AA)
        nose = self.pixel(pose.x + 0.2 * math.cos(pose.yaw), pose.y + 0.2 * math.sin(pose.yaw))
        cv2.line(canvas, self.robot[-1], nose, (0, 200, 0), thickness, cv2.LINE_AA)
        return canvas


def _record_camera(image, target, size, t, twist):
    frame = vision.draw_target(image, target)
    width, height = size
    if frame.shape[:2] != (height, width):
        frame = cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)
    scale = width / 640
    cv2.putText(frame, f"t={t:4.1f}s v={twist.linear_x:.2f} w={twist.angular_z:+.2f}",
                (5, frame.shape[0] - 8), cv2.FONT_HERSHEY_SIMPLEX, max(0.8 * scale, 0.35), (255, 255, 255),
                1, cv2.LINE_AA)
    return frame


def follow(world, detector=vision.find_target, controller=None, duration=20.0, camera_hz=30.0,
           latency_frames=0, record=False, *, stop_when_reached=False, record_fps=15.0, record_width=320,
           progress=False, safety=None, on_frame=None):
    """Run the camera -> detector -> controller -> wheels loop on ``world`` and record it.

    The run starts from the world's current state (``sim.World(seed=...)`` places robot and ball;
    call ``world.reset()`` to start a scenario again) and advances its clock.

    Parameters
    ----------
    world : sim.World
        The simulated arena.
    detector : callable
        ``bgr image (H, W, 3) uint8 -> Target | None``; default the article's
        :func:`q1course.vision.find_target`. Anything with ``.x`` and ``.y`` (pixels) will do.
    controller : callable or None
        ``Target | None -> Twist | None``; ``None`` returned keeps the last command (as in ROS).
        Default: the article's controller for the world's camera,
        :func:`~q1course.controller.article_controller` (exactly ``PController()`` at 640x480).
        If it has ``reset()``, it is called first, so runs do not depend on earlier ones; if it
        has ``image_width``, it must match the world's.
    duration : float
        Simulated seconds to run, > 0.
    camera_hz : float
        Camera frames (and commands) per second, > 0; at most the physics rate.
    latency_frames : float
        Frames between taking an image and applying its command, >= 0. Fractions are allowed:
        1.3 at 30 Hz is one frame of transport plus 10 ms of processing.
    record : bool
        Keep video frames (camera with detection, top-down view) at ``record_fps``.
    stop_when_reached : bool
        End at the first frame touching the ball (keyword only; default runs the whole duration).
    record_fps : float
        Frames per second recorded when ``record`` (at most ``camera_hz``).
    record_width : int
        Width in pixels of the recorded camera frames (rounded down to even, as video encoders
        need); the top view is as high as they are.
    progress : bool
        Show a tqdm progress bar on stderr (for the command line, not for notebooks).
    safety : object or None
        Sits between controller and wheels (keyword only): each frame ``safety.step(command, t)``
        gets the controller's fresh Twist (``None`` when it published nothing) and the world's
        time in seconds, and its Twist is what reaches the wheels and is recorded; e.g. a
        :class:`q1course.safety.SafetyLayer`. ``reset()``, if it has one, is called first.
    on_frame : callable or None
        ``on_frame(t, image, target, command)``, called once per camera frame after the command
        is decided: ``t`` the world's time at capture (s), ``image`` the BGR frame (not a copy:
        do not modify it), ``target`` the detection or ``None``, ``command`` the Twist being sent.
        For writers that stream frames out (:mod:`q1course.rosbag`) instead of keeping them.

    Returns
    -------
    Episode
    """
    if not isinstance(world, sim.World):
        raise TypeError(f"world must be a q1course.sim.World, got {type(world).__name__}")
    if not callable(detector):
        raise TypeError(f"detector must be callable bgr -> Target | None, got {detector!r}")
    if controller is None:
        controller = article_controller(world.intrinsics)
    if not callable(controller):
        raise TypeError(f"controller must be callable Target | None -> Twist, got {controller!r}")
    if on_frame is not None and not callable(on_frame):
        raise TypeError(f"on_frame must be None or callable (t, image, target, command), got {on_frame!r}")
    width = getattr(controller, "image_width", None)
    if width is not None and width != world.width:
        raise ValueError(f"controller.image_width is {width} px but the world's images are {world.width} px "
                         f"wide: build the controller with image_width={world.width} (and scale kp by "
                         f"{width}/{world.width})")
    duration = _positive("duration", duration)
    camera_hz = _positive("camera_hz", camera_hz)
    if camera_hz > 1 / world.timestep:
        raise ValueError(f"camera_hz must be at most the physics rate {1 / world.timestep:g} Hz, got {camera_hz!r}")
    if isinstance(latency_frames, bool) or not hasattr(latency_frames, "__float__") or not (
            math.isfinite(float(latency_frames)) and float(latency_frames) >= 0):
        raise ValueError(f"latency_frames must be a number of frames >= 0, got {latency_frames!r}")
    latency_frames = float(latency_frames)
    record_fps = _positive("record_fps", record_fps)
    if (isinstance(record_width, bool) or not isinstance(record_width, (int, np.integer))
            or not 16 <= record_width <= 1280):
        raise ValueError(f"record_width must be an int number of pixels in 16..1280, got {record_width!r}")
    record_every = max(1, round(camera_hz / record_fps))
    if hasattr(controller, "reset"):
        controller.reset()
    if safety is not None:
        if not callable(getattr(safety, "step", None)):
            raise TypeError(f"safety must have step(command, t) -> Twist, got {safety!r}")
        if hasattr(safety, "reset"):
            safety.reset()

    n = int(round(duration * camera_hz))
    rows = {name: np.full(n, np.nan) for name in _PER_TICK}
    stages = dict.fromkeys(("render", "detect", "control", "physics", "record", "bookkeeping"), 0.0)
    camera_frames, top_frames, frame_times = [], [], []
    if record:
        # Video encoders (H.264, yuv420p) need even frame sizes.
        record_size = (record_width - record_width % 2, 0)
        height = int(round(world.height * record_size[0] / world.width))
        record_size = (record_size[0], max(16, height - height % 2))
        top = _TopView(world, record_size[1])
    limit = world.max_wheel_speed
    radius, track = world.wheel_radius, world.track_width
    # Integer physics-step clock: frame k is taken at step round(k * per_frame) and its command
    # reaches the wheels at step round((k + latency_frames) * per_frame), so frames stay
    # 1/camera_hz apart on average (16 or 17 steps at 30 Hz) and fractional latencies are exact.
    per_frame = 1.0 / (camera_hz * world.timestep)
    pending = deque()  # (step at which it reaches the wheels, Twist)
    command = Twist(0.0, 0.0)  # the controller's last published command
    wheels = (0.0, 0.0)  # what the wheels are driven at; at rest until the first command arrives
    done = 0  # physics steps taken in this episode
    start = world.time
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n, unit="frame", desc=f"{world.scenario} seed {world.seed}", file=sys.stderr)
    clock = _time.perf_counter
    last = n
    try:
        for k in range(n):
            t0 = clock()
            image = world.render()
            t1 = clock()
            target = _check_target(detector(image))
            t2 = clock()
            published = controller(target)
            fresh = None if published is None else _check_twist(published)
            if safety is not None:
                command = _check_twist(safety.step(fresh, world.time))
            elif fresh is not None:
                command = fresh
            pending.append((round((k + latency_frames) * per_frame), command))
            t3 = clock()
            pose, ball = world.robot_pose(), world.ball_position()
            distance = math.hypot(ball[0] - pose.x, ball[1] - pose.y)
            values = (world.time, pose.x, pose.y, pose.yaw, ball[0], ball[1], distance, world.ball_bearing(),
                      math.nan if target is None else float(target.x),
                      math.nan if target is None else float(target.y),
                      float(getattr(target, "area", math.nan)) if target is not None else math.nan,
                      command.linear_x, command.angular_z, math.nan, math.nan)
            for name, value in zip(_PER_TICK, values):
                rows[name][k] = value
            t4 = clock()
            if record and k % record_every == 0:
                camera_frames.append(_record_camera(image, target, record_size, world.time - start, command))
                top_frames.append(top.draw(world.render_top(top.size), pose, ball))
                frame_times.append(world.time)
            if on_frame is not None:
                on_frame(world.time, image, target, command)
            t5 = clock()
            next_frame = max(done + 1, round((k + 1) * per_frame))
            while pending and pending[0][0] < next_frame:
                when, applied = pending.popleft()
                if when > done:
                    world.step((when - done) * world.timestep)
                    done = when
                wheels = world.set_wheel_speeds(*wheel_speeds(applied, radius, track, limit))
            world.step((next_frame - done) * world.timestep)
            done = next_frame
            t6 = clock()
            rows["wheel_left"][k], rows["wheel_right"][k] = wheels
            stages["render"] += t1 - t0
            stages["detect"] += t2 - t1
            stages["control"] += t3 - t2
            stages["bookkeeping"] += t4 - t3
            stages["record"] += t5 - t4
            stages["physics"] += t6 - t5
            if bar is not None:
                bar.update(1)
            if stop_when_reached and distance <= TOUCH_DISTANCE:
                last = k + 1
                break
    finally:
        if bar is not None:
            bar.close()
    rows = {name: values[:last] for name, values in rows.items()}
    frames = {}
    if record:
        frames = dict(camera_frames=np.stack(camera_frames), top_frames=np.stack(top_frames),
                      frame_times=np.asarray(frame_times))
    return Episode(**rows, scenario=world.scenario, seed=world.seed, camera_hz=camera_hz,
                   latency_frames=latency_frames, image_width=world.width, image_height=world.height,
                   fx=world.intrinsics.fx, stage_seconds=stages, **frames)
