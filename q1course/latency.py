"""Where the loop's time goes (lesson 6): a per-stage profiler, stamped targets, a pipelined loop.

:func:`profile_loop` runs the camera -> detector -> controller -> wheels loop with a stopwatch
on each stage of the article's pipeline (render, colour conversion, ``inRange``, morphology,
contours, control, physics) and measures the end-to-end latency from capture to command with the
image's stamp carried through the :class:`~q1course.vision.Target`, the way the article's
``PointStamped`` should copy ``msg.header.stamp``. :func:`run_loop` runs the same loop serially
or pipelined (detection of frame k overlaps the physics and rendering of frame k + 1, one frame
later). Wall-clock figures depend on the machine and its load: compare them within one run.
"""

import dataclasses
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from q1course import analysis, loop, sim, vision
from q1course._checks import function, instance_of, integer, real_number
from q1course.camera import Q1_CAMERA
from q1course.controller import article_controller
from q1course.kinematics import wheel_speeds

STAGES = ("render", "colour", "inrange", "morphology", "contours", "control", "physics")
"""The profiled stages, in loop order (``colour`` is BGR -> HSV, ``contours`` includes the
largest blob and its moments, ``control`` the controller and the wheel speeds)."""

_KERNEL = np.ones((5, 5), np.uint8)


def stamped(target, stamp):
    """``target`` carrying the capture time ``stamp`` (s) of its image, or None for None.

    What the article's detector should do with ``point_msg.header.stamp = msg.header.stamp``
    instead of stamping with the time of processing.
    """
    if target is None:
        return None
    return dataclasses.replace(target, stamp=real_number("stamp", stamp))


@dataclass(eq=False)
class StageProfile:
    """Seconds per stage per frame of one profiled run.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    seconds : dict
        Stage name (see :data:`STAGES`) -> ndarray of wall-clock seconds, one per frame.
    latency : ndarray
        Capture (render start) to command, wall-clock seconds per frame, from the Target's stamp.
    targets : list
        What the detector saw each frame (stamped Targets or None).
    """

    width: int
    height: int
    seconds: dict
    latency: np.ndarray
    targets: list

    @property
    def frames(self):
        """Number of profiled frames."""
        return len(self.latency)

    def median_ms(self):
        """Stage -> median milliseconds per frame."""
        return {stage: 1e3 * float(np.median(s)) for stage, s in self.seconds.items()}

    def p95_ms(self):
        """Stage -> 95th-percentile milliseconds per frame."""
        return {stage: 1e3 * float(np.percentile(s, 95)) for stage, s in self.seconds.items()}


def _article_stages(image, lap):
    """The article's detector, timed stage by stage: same result as ``vision.find_target``."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    lap("colour")
    (low1, high1), (low2, high2) = vision.RED
    mask = cv2.bitwise_or(
        cv2.inRange(hsv, np.array(low1, np.uint8), np.array(high1, np.uint8)),
        cv2.inRange(hsv, np.array(low2, np.uint8), np.array(high2, np.uint8)),
    )
    lap("inrange")
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _KERNEL)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _KERNEL)
    lap("morphology")
    contour, area = vision._largest_blob(mask, 0.0)
    center = None if contour is None else vision.centroid(contour)
    lap("contours")
    return None if center is None else vision.Target(float(center[0]), float(center[1]), area)


def profile_loop(width=640, height=480, frames=60, seed=0, scenario="static", camera_hz=30.0):
    """Profile ``frames`` frames of the article's loop on a fresh ``sim.World``.

    Parameters
    ----------
    width, height : int
        Camera image size in pixels.
    frames : int
        Frames to run, >= 1 (after one warm-up frame, not counted).
    seed, scenario
        As :class:`q1course.sim.World`.
    camera_hz : float
        Simulated frames per second (the physics advances ``1 / camera_hz`` s per frame).

    Returns
    -------
    StageProfile
    """
    frames = integer("frames", frames, minimum=1)
    camera_hz = real_number("camera_hz", camera_hz, minimum=0, strict=True)
    seconds = {stage: np.zeros(frames) for stage in STAGES}
    latency, targets = np.zeros(frames), []
    with sim.World(seed=seed, scenario=scenario, width=width, height=height) as world:
        controller = article_controller(world.intrinsics)
        geometry = (world.wheel_radius, world.track_width, world.max_wheel_speed)
        world.render()  # warm-up: the first frame builds the renderer
        last = [0.0]

        for k in range(-1, frames):  # frame -1 warms OpenCV up too

            def lap(stage, k=k):
                now = time.perf_counter()
                if k >= 0:
                    seconds[stage][k] = now - last[0]
                last[0] = now

            capture = last[0] = time.perf_counter()
            image = world.render()
            lap("render")
            target = stamped(_article_stages(image, lap), capture)
            command = controller(target)
            if command is not None:
                world.set_wheel_speeds(*wheel_speeds(command, *geometry))
            lap("control")
            if k >= 0:
                latency[k] = last[0] - capture if target is None else last[0] - target.stamp
                targets.append(target)
            world.step(1.0 / camera_hz)
            lap("physics")
    return StageProfile(int(width), int(height), seconds, latency, targets)


@dataclass(eq=False)
class LoopRun:
    """A serial or pipelined run of :func:`run_loop`.

    Attributes
    ----------
    pipelined : bool
    seconds_per_frame : float
        Wall-clock seconds per loop iteration (the reciprocal of the throughput).
    latency : ndarray
        Wall-clock seconds from each frame's capture to its command.
    lag_frames : ndarray
        Loop iterations from each frame's capture to its command: 0 serial, 1 pipelined.
    targets : list
        The detector's answer per frame.
    """

    pipelined: bool
    seconds_per_frame: float
    latency: np.ndarray
    lag_frames: np.ndarray
    targets: list

    @property
    def frames_per_second(self):
        """Throughput of the loop in frames per wall-clock second."""
        return 1.0 / self.seconds_per_frame


def run_loop(world, detector=vision.find_target, frames=60, pipelined=False, camera_hz=30.0):
    """Run the loop on ``world`` for ``frames`` frames, serially or pipelined, and time it.

    Serial: render frame k, detect, command, step the physics. Pipelined: while a worker thread
    detects frame k, the main thread steps the physics and renders frame k + 1; frame k's command
    is sent once frame k + 1 has been rendered, one frame later (OpenCV and MuJoCo's renderer
    release the GIL, so the two threads can use both cores).

    Parameters
    ----------
    world : sim.World
        Run from its current state; its clock advances.
    detector : callable
        ``bgr -> Target | None``.
    frames : int
        Frames to run, >= 2.
    pipelined : bool
    camera_hz : float
        Simulated frames per second.

    Returns
    -------
    LoopRun
    """
    instance_of("world", world, sim.World, "a q1course.sim.World")
    function("detector", detector, "bgr -> Target | None")
    frames = integer("frames", frames, minimum=2)
    period = 1.0 / real_number("camera_hz", camera_hz, minimum=0, strict=True)
    controller = article_controller(world.intrinsics)
    geometry = (world.wheel_radius, world.track_width, world.max_wheel_speed)
    latency, lag, targets = np.zeros(frames), np.zeros(frames), []

    def command(k, target, capture):
        twist = controller(target)
        if twist is not None:
            world.set_wheel_speeds(*wheel_speeds(twist, *geometry))
        latency[k] = time.perf_counter() - capture
        targets.append(target)

    detector(world.render())  # warm-up, outside the timing
    start = time.perf_counter()
    if not pipelined:
        for k in range(frames):
            capture = time.perf_counter()
            command(k, stamped(detector(world.render()), capture), capture)
            world.step(period)
    else:
        with ThreadPoolExecutor(max_workers=1) as worker:
            capture = time.perf_counter()
            pending = worker.submit(detector, world.render())
            for k in range(frames):
                world.step(period)
                if k + 1 < frames:
                    next_capture = time.perf_counter()
                    next_pending = worker.submit(detector, world.render())
                    lag[k] = 1
                command(k, stamped(pending.result(), capture), capture)
                if k + 1 < frames:
                    capture, pending = next_capture, next_pending
    seconds = (time.perf_counter() - start) / frames
    return LoopRun(bool(pipelined), seconds, latency, lag, targets)


def slow_detector(scale=3):
    """The article's detector on the image enlarged ``scale`` times, centroid mapped back: the
    same kind of work as a heavy detector (several ms, in OpenCV, which releases the GIL).

    Returns
    -------
    callable
        ``bgr -> Target | None`` in the original image's pixels.
    """
    scale = integer("scale", scale, minimum=1)

    def detect(bgr):
        big = cv2.resize(bgr, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        target = vision.find_target(big)
        if target is None:
            return None
        # Big pixel j covers original pixel j // scale, whose centre is at (j - (scale-1)/2)/scale.
        half = (scale - 1) / 2
        return vision.Target(
            (target.x - half) / scale, (target.y - half) / scale, target.area / scale**2
        )

    return detect


def latency_frames(seconds, camera_hz=30.0):
    """A latency in seconds as frame periods at ``camera_hz`` (lesson 3's sampled model's unit)."""
    return real_number("seconds", seconds, minimum=0) * real_number(
        "camera_hz", camera_hz, minimum=0, strict=True
    )


@dataclass(frozen=True)
class Budget:
    """What a latency leaves the steering loop, from lesson 3's sampled model.

    Attributes
    ----------
    latency_ms : float
        Capture-to-command latency in milliseconds.
    delay_frames : float
        The same in frame periods.
    phase_margin_deg : float
        Phase margin with the gain ``kp`` asked about (the article's by default).
    max_stable_kp : float
        Largest stable gain of the sampled model, rad/s per pixel.
    recommended_kp : float
        Fastest gain with 60 degrees of phase margin, rad/s per pixel, from the continuous model
        with the sampled loop's equivalent delay (latency plus half a frame for the hold,
        :func:`~q1course.analysis.equivalent_delay`): within a few percent of the sampled
        model's, and twenty times quicker to compute.
    """

    latency_ms: float
    delay_frames: float
    phase_margin_deg: float
    max_stable_kp: float
    recommended_kp: float


def budget(fx, seconds, camera_hz=30.0, kp=None):
    """:class:`Budget` of a loop whose commands come ``seconds`` after their image.

    Parameters
    ----------
    fx : float
        Focal length in pixels (``world.intrinsics.fx``).
    seconds : float
        Capture-to-command latency in seconds, >= 0.
    camera_hz : float
        Frames per second.
    kp : float or None
        Gain for the phase margin, rad/s per pixel; default the article's scaled to ``fx``.
    """
    fx = real_number("fx", fx, minimum=0, strict=True)
    frames = latency_frames(seconds, camera_hz)
    kp = 0.01 * Q1_CAMERA.fx / fx if kp is None else real_number("kp", kp, minimum=0, strict=True)
    margins = analysis.margins_of(analysis.sampled_heading_loop(kp, fx, camera_hz, frames))
    return Budget(
        latency_ms=1e3 * float(seconds),
        delay_frames=frames,
        phase_margin_deg=margins.phase_margin_deg,
        max_stable_kp=analysis.max_stable_kp_sampled(fx, camera_hz, frames),
        recommended_kp=analysis.recommended_kp(fx, analysis.equivalent_delay(camera_hz, frames)),
    )


def record_frames(world, duration=4.0, camera_hz=30.0, **follow_kwargs):
    """The camera frames of a closed-loop episode (the article's detector driving), and the episode.

    Parameters
    ----------
    world : sim.World
        Run from its current state.
    duration, camera_hz
        As :func:`q1course.loop.follow`; other keywords go to it too.

    Returns
    -------
    (ndarray (N, H, W, 3) uint8, Episode)
    """
    frames = []
    episode = loop.follow(
        world,
        duration=duration,
        camera_hz=camera_hz,
        on_frame=lambda t, image, target, command: frames.append(image.copy()),
        **follow_kwargs,
    )
    return np.stack(frames), episode
