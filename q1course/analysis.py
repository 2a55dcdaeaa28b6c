"""Linear models of the steering loop (python-control 0.10), and a small nonlinear check.

The model (derived in ``notebooks/03_p_control_analysis.ipynb``): a target at bearing ``beta``
(rad, positive left) shows at pixel error ``e = fx * tan(beta) ~ fx * beta``; the controller
turns at ``omega = kp * e``; turning changes the bearing as ``d(beta)/dt = -omega``. So the loop
gain is ``K = kp * fx`` (1/s) and, with a camera-to-command latency ``tau`` (s), the open loop is

    L(s) = K * exp(-tau * s) / s

The model turns the robot about its camera. The course's Q1 turns about its wheel axle with the
camera 0.085 m ahead, so a turn also moves the camera sideways and the true loop gain is
``K * d / (d - 0.085)`` for a target ``d`` metres from the axle (+6 % at 1.5 m, twice at 0.17 m);
:func:`simulate_heading` makes the same simplification.

Closed forms for this loop (the tests check the functions below against them): gain crossover
``omega_c = K`` rad/s, phase margin ``90 - K * tau * 180 / pi`` degrees, stable for
``K < pi / (2 * tau)``. Sampled at the camera rate with a zero-order hold and no extra delay,
``L(z) = K * Ts / (z - 1)``, stable for ``K * Ts < 2``.

Conventions: ``kp`` in rad/s per pixel, ``fx`` in pixels, delays in seconds, frequencies in
rad/s, phase in degrees. Functions are pure (``simulate_heading`` only updates the state of the
controller it is given); systems are ``control.TransferFunction``.
"""

import math
import warnings
from collections import deque
from dataclasses import dataclass

import control as ct
import numpy as np

from q1course._checks import integer, real_number
from q1course.camera import Q1_CAMERA, pixel_of_bearing
from q1course.controller import Twist
from q1course.kinematics import wrap_angle
from q1course.vision import Target


def _order(pade_order):
    integer("pade_order", pade_order, minimum=1)
    return int(pade_order)


def _gain(kp, fx):
    return real_number("kp", kp, minimum=0, strict=True) * real_number(
        "fx", fx, minimum=0, strict=True
    )


def heading_loop(kp, fx, delay=0.0, pade_order=3):
    """Open loop ``L(s) = kp * fx * exp(-delay * s) / s`` with the delay as a Padé approximation.

    Parameters
    ----------
    kp : float
        Steering gain in rad/s per pixel, > 0.
    fx : float
        Horizontal focal length in pixels (``camera.Q1_CAMERA.fx`` = 529.08 at 640 px).
    delay : float
        Camera-to-command latency in seconds, >= 0.
    pade_order : int
        Order of the Padé approximation of ``exp(-delay * s)``.

    Returns
    -------
    control.TransferFunction
        Continuous-time loop gain from bearing error (rad) to robot heading (rad):
        ``1 + L(s) = 0`` gives the closed-loop poles.
    """
    gain = _gain(kp, fx)
    delay = real_number("delay", delay, minimum=0)
    order = _order(pade_order)
    loop = ct.tf([gain], [1.0, 0.0])
    if delay > 0:
        num, den = ct.pade(delay, order)
        loop = loop * ct.tf(num, den)
    return ct.tf(loop.num[0][0], loop.den[0][0], name="heading_loop")


def closed_loop(kp, fx, delay=0.0, pade_order=3):
    """Closed loop ``L / (1 + L)``: the robot's heading following a step in target bearing.

    Same parameters as :func:`heading_loop`. The pixel error is ``fx * (1 - output)`` per radian
    of step; ``control.step_info`` of this system gives rise and settling times in seconds.
    """
    return ct.feedback(heading_loop(kp, fx, delay, pade_order), 1, name="closed_loop")


def sampled_heading_loop(kp, fx, camera_hz=30.0, delay_frames=0):
    """Open loop sampled at the camera rate: zero-order hold plus ``delay_frames`` of latency.

    The command computed from frame ``k`` is held (zero-order hold) and starts ``delay_frames``
    frame periods after the frame was taken. With ``delay_frames = d + f`` (``d`` whole frames,
    ``0 <= f < 1``) and ``Ts = 1 / camera_hz`` the exact discrete loop is::

        L(z) = K * ((1 - f) * Ts * z + f * Ts) / (z**(d + 1) * (z - 1))

    which is ``K * Ts / (z - 1)`` (``control.sample_system`` of ``K / s``) for ``delay_frames = 0``.

    Parameters
    ----------
    kp : float
        Steering gain in rad/s per pixel, > 0.
    fx : float
        Focal length in pixels, > 0.
    camera_hz : float
        Frame rate in frames per second, > 0.
    delay_frames : float
        Latency from taking a frame to applying its command, in frame periods, >= 0
        (fractions allowed: 10 ms of processing at 30 Hz is 0.3 frames).

    Returns
    -------
    control.TransferFunction
        Discrete-time, ``dt = 1 / camera_hz`` seconds.
    """
    gain = _gain(kp, fx)
    period = 1.0 / real_number("camera_hz", camera_hz, minimum=0, strict=True)
    frames = real_number("delay_frames", delay_frames, minimum=0)
    whole = math.floor(frames)
    fraction = frames - whole
    if fraction > 1 - 1e-9:  # 0.9999999999 frames is one frame, not a near-cancelling zero
        whole, fraction = whole + 1, 0.0
    loop = ct.sample_system(ct.tf([gain], [1.0, 0.0]), period, method="zoh")
    if fraction > 1e-9:
        # Part of each hold interval still sees the previous command (modified z-transform).
        loop = loop * ct.tf([1.0 - fraction, fraction], [1.0, 0.0], period)
    if whole:
        loop = loop * ct.tf([1.0], [1.0] + [0.0] * whole, period)
    return ct.tf(loop.num[0][0], loop.den[0][0], period, name="sampled_heading_loop")


def equivalent_delay(camera_hz=30.0, delay_frames=0.0):
    """Continuous-time delay in seconds that mimics a sampled loop: ``(delay_frames + 0.5) / camera_hz``.

    A zero-order hold delays the command by half a frame on average; use this ``delay`` in
    :func:`heading_loop` to compare the continuous model with :func:`sampled_heading_loop`.
    """
    hz = real_number("camera_hz", camera_hz, minimum=0, strict=True)
    return (real_number("delay_frames", delay_frames, minimum=0) + 0.5) / hz


@dataclass(frozen=True)
class Margins:
    """Stability margins of an open loop.

    Attributes
    ----------
    gain_margin : float
        Stable loop: factor by which the gain can grow before instability (``inf`` if never),
        > 1. Unstable loop: factor (< 1) the gain must be multiplied by to become stable, ``nan``
        if lowering it does not help. So ``gain_margin > 1`` exactly when the closed loop is stable.
    phase_margin_deg : float
        Phase margin in degrees.
    crossover_rad_s : float
        Gain crossover frequency in rad/s (where ``|L| = 1``); about the closed-loop bandwidth.
    phase_crossover_rad_s : float
        Frequency in rad/s of the -180 degree crossing that sets ``gain_margin`` (``nan`` if none).
    delay_margin_s : float
        Extra latency in seconds the loop tolerates before instability: phase margin / crossover.
    """

    gain_margin: float
    phase_margin_deg: float
    crossover_rad_s: float
    phase_crossover_rad_s: float
    delay_margin_s: float


def _closed_loop_stable(num, den, gain, dt):
    """Whether ``1 + gain * num / den = 0`` has all roots strictly inside the stability region."""
    roots = np.roots(np.polyadd(den, gain * np.asarray(num)))
    if dt:
        return bool(np.all(np.abs(roots) < 1.0))
    return bool(np.all(roots.real < 0.0))


def _critical_gains(loop, num, den):
    """Gain factors ``k > 0`` at which a closed-loop pole of ``k * loop`` sits on the stability boundary.

    They are the points where the frequency response crosses the negative real axis,
    ``k = -1 / L``. ``control.stability_margins(..., returnall=True, method="poly")`` finds the
    crossings inside the band; the Nyquist frequency of a discrete loop (``z = -1``, where the
    ZOH integrator crosses) is added here because python-control 0.10 leaves it out. A crossing
    at an open-loop pole on the boundary (the integrator at DC) is the gain ``k = 0``, not a
    margin, and is dropped. Returns ``(gains, frequencies)`` sorted by gain.
    """
    _, _, _, w180, _, _ = ct.stability_margins(loop, returnall=True, method="poly")
    w180 = np.atleast_1d(np.asarray(w180, dtype=float))
    dt = loop.dt if ct.isdtime(loop, strict=True) else 0
    if dt:
        w180 = w180[w180 < math.pi / dt * (1 - 1e-9)]  # z = -1 is handled below, once
        points = np.exp(1j * w180 * dt)
    else:
        points = 1j * w180
    scale = np.sum(np.abs(den))  # |den| on the boundary, relative to its coefficients
    pairs = [(w, p) for w, p in zip(w180, points) if abs(np.polyval(den, p)) > 1e-9 * scale]
    if dt:
        pairs.append((math.pi / dt, -1.0 + 0j))
    found = []
    for w, p in pairs:
        value = complex(np.polyval(num, p) / np.polyval(den, p))
        if value.real < 0 and abs(value.imag) <= 1e-6 * abs(value):
            found.append((-1.0 / value.real, float(w)))
    found.sort()
    return [k for k, _ in found], [w for _, w in found]


def margins_of(loop):
    """:class:`Margins` of any SISO open loop (continuous or discrete transfer function or state space).

    Phase margin and gain crossover come from ``control.stability_margins``. The gain margin is
    not its pick: with many phase crossovers (a long delay crosses the negative real axis once
    per ``2 pi / delay``) python-control returns the crossing whose gain is closest to 1 in
    either direction, which for an unstable delayed loop can be a crossing above 1. Here every
    crossing is a gain at which stability can change, and the closed-loop poles decide which
    side of them the loop is on:

    - stable loop: the gain margin is the smallest crossing gain above 1 (``inf`` if none);
    - unstable loop: it is the largest gain below 1 at which the loop becomes stable when the
      gain is reduced (``< 1``: multiply the gain by it, or less), ``nan`` if no reduction helps;
    - a crossing within 1e-6 of 1 (a pole on the boundary, up to rounding): that crossing, ~1.

    So ``gain_margin > 1`` exactly when the closed loop ``loop / (1 + loop)`` is stable.
    """
    if not isinstance(loop, ct.LTI) or isinstance(loop, ct.FrequencyResponseData):
        raise TypeError(
            f"loop must be a control.TransferFunction or StateSpace system, got {type(loop).__name__}"
        )
    if not loop.issiso():
        raise ValueError(
            f"loop must be SISO, got {loop.ninputs} inputs and {loop.noutputs} outputs"
        )
    tf = loop if isinstance(loop, ct.TransferFunction) else ct.tf(loop)
    num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
    den = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
    dt = tf.dt if ct.isdtime(tf, strict=True) else 0
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        # Evaluating an integrator at z = 1 (omega = 0) divides by zero inside python-control.
        warnings.simplefilter("ignore")
        _, pm, _, _, wgc, _ = ct.stability_margins(tf)
        gains, freqs = _critical_gains(tf, num, den)
    pm, wgc = float(pm), float(wgc)
    gm, wpc = math.inf, math.nan
    boundary = [(k, w) for k, w in zip(gains, freqs) if abs(k - 1.0) <= 1e-6]
    if boundary:
        # A closed-loop pole within 1e-6 of the boundary: its side is rounding, the margin is 1
        # (and stays continuous in the loop's parameters, e.g. for a root finder on gm - 1).
        gm, wpc = boundary[0]
    elif _closed_loop_stable(num, den, 1.0, dt):
        above = [(k, w) for k, w in zip(gains, freqs) if k > 1.0]
        if above:
            gm, wpc = above[0]
    else:
        gm = math.nan
        below = [(k, w) for k, w in zip(gains, freqs) if k < 1.0]
        for i in range(len(below) - 1, -1, -1):
            k, w = below[i]
            floor = below[i - 1][0] if i else 0.0
            # Stability is constant between neighbouring critical gains: test just below k.
            if _closed_loop_stable(num, den, math.sqrt(k * max(floor, 0.5 * k)), dt):
                gm, wpc = k, w
                break
    delay_margin = math.radians(pm) / wgc if wgc > 0 and math.isfinite(wgc) else math.inf
    return Margins(
        gain_margin=gm,
        phase_margin_deg=pm,
        crossover_rad_s=wgc,
        phase_crossover_rad_s=wpc,
        delay_margin_s=delay_margin,
    )


def margins(kp, fx, delay=0.0, pade_order=3):
    """:class:`Margins` of :func:`heading_loop` (closed forms: ``omega_c = K``, PM = 90 - K tau 180/pi)."""
    return margins_of(heading_loop(kp, fx, delay, pade_order))


def max_stable_kp(fx, delay, pade_order=3):
    """Largest stable gain in rad/s per pixel for a latency ``delay`` (s): ``pi / (2 * delay * fx)``.

    Computed from the gain margin of the Padé model, so it is what python-control predicts;
    ``inf`` when ``delay == 0`` (an integrator with no delay is stable at any gain).
    """
    fx = real_number("fx", fx, minimum=0, strict=True)
    if real_number("delay", delay, minimum=0) == 0:
        return math.inf
    return margins(1.0 / fx, fx, delay, pade_order).gain_margin / fx


def max_stable_kp_sampled(fx, camera_hz=30.0, delay_frames=0):
    """Largest stable gain in rad/s per pixel of :func:`sampled_heading_loop`.

    Without extra delay the loop is stable for ``kp * fx / camera_hz < 2``; each frame of delay
    lowers the limit: with ``N`` whole frames ``z**(N+1) - z**N + K * Ts`` has its roots inside the
    unit circle for ``K * Ts < 2 * sin(pi / (2 * (2 * N + 1)))`` (one frame: ``< 1``).
    """
    fx = real_number("fx", fx, minimum=0, strict=True)
    return margins_of(sampled_heading_loop(1.0 / fx, fx, camera_hz, delay_frames)).gain_margin / fx


def recommended_kp(fx, delay, min_phase_margin_deg=60.0, camera_hz=None, pade_order=3):
    """Fastest gain (rad/s per pixel) that keeps at least ``min_phase_margin_deg`` of phase margin.

    Phase margin falls as the gain rises, so the largest gain with enough margin gives the
    fastest response that is still well damped. For this delay-dominated loop 60 degrees (the
    default) gives about 5 % overshoot; the textbook minimum of 45 degrees gives about 27 %.

    Parameters
    ----------
    fx : float
        Focal length in pixels.
    delay : float
        Camera-to-command latency in seconds (frame latency + processing), >= 0.
    min_phase_margin_deg : float
        Required phase margin in degrees, in (0, 90); default 60.
    camera_hz : float or None
        ``None``: continuous model :func:`heading_loop` with ``delay``. A frame rate: the sampled
        model :func:`sampled_heading_loop` with ``delay_frames = delay * camera_hz`` (adds the
        zero-order hold's half-frame lag).
    pade_order : int
        Padé order for the continuous model.

    Returns
    -------
    float
        ``kp`` in rad/s per pixel; ``inf`` for a continuous loop without delay (always 90 degrees).
    """
    fx = real_number("fx", fx, minimum=0, strict=True)
    delay = real_number("delay", delay, minimum=0)
    pm_min = real_number("min_phase_margin_deg", min_phase_margin_deg, minimum=0, strict=True)
    if pm_min >= 90:
        raise ValueError(
            f"min_phase_margin_deg must be < 90 (the integrator alone has 90), got {pm_min!r}"
        )
    if camera_hz is None:
        if delay == 0:
            return math.inf

        def loop(gain):
            return heading_loop(gain / fx, fx, delay, pade_order)

        upper = math.pi / (2 * delay)  # phase margin is 0 here
    else:
        hz = real_number("camera_hz", camera_hz, minimum=0, strict=True)

        def loop(gain):
            return sampled_heading_loop(gain / fx, fx, hz, delay * hz)

        # Phase margin is 0 at the stability limit. (Not K * Ts = 2: a fraction of a frame of
        # delay below one half is stable beyond it, e.g. 0.3 frames up to K * Ts = 1 / 0.3.)
        upper = margins_of(loop(1.0)).gain_margin
    lower = upper * 1e-3
    if margins_of(loop(lower)).phase_margin_deg < pm_min:
        raise ValueError(f"no gain reaches {pm_min} degrees of phase margin with delay={delay} s")
    for _ in range(40):  # bisection in log(gain): 40 halvings of a 1000x range is ~1e-11 relative
        middle = math.sqrt(lower * upper)
        # inf: python-control found no crossover (tiny gain, far below any phase trouble)
        if margins_of(loop(middle)).phase_margin_deg >= pm_min:
            lower = middle
        else:
            upper = middle
    return lower / fx


@dataclass(frozen=True)
class HeadingRun:
    """One nonlinear run of :func:`simulate_heading`, one entry per camera frame.

    Attributes
    ----------
    t : ndarray
        Time of each frame in seconds.
    bearing : ndarray
        Target bearing in radians (positive left) when the frame was taken.
    distance : ndarray
        Distance to the target in metres (``inf`` for a target at infinity).
    target_x : ndarray
        Pixel column of the target in the frame, ``nan`` when it was out of view.
    linear_x, angular_z : ndarray
        Command computed from the frame, m/s and rad/s (applied ``delay`` seconds later).
    reached : bool
        Whether the run ended because ``distance <= stop_distance``.
    """

    t: np.ndarray
    bearing: np.ndarray
    distance: np.ndarray
    target_x: np.ndarray
    linear_x: np.ndarray
    angular_z: np.ndarray
    reached: bool


def simulate_heading(
    controller,
    bearing0,
    distance0=math.inf,
    camera=Q1_CAMERA,
    camera_hz=30.0,
    delay=0.0,
    duration=3.0,
    stop_distance=0.0,
    ball_radius=0.04,
):
    """Run a controller against an ideal camera and a unicycle robot (numpy only, no MuJoCo).

    The robot starts at rest at the origin; the target sits at ``bearing0`` and ``distance0``.
    Every frame (``1 / camera_hz`` s) the target is projected with ``camera`` (visible when its
    centre is inside the image and in front), passed to ``controller`` as a
    :class:`~q1course.vision.Target` (or ``None``), and the returned Twist is applied ``delay``
    seconds later and held until the next one (zero-order hold). Motion between commands is
    integrated exactly. This keeps every nonlinearity of the real loop (``tan`` projection,
    clamp, dead-band, field of view, ``v / d`` growth near the target) but none of the physics.

    Parameters
    ----------
    controller : callable
        ``Target | None -> Twist``, e.g. :class:`~q1course.controller.PController`.
    bearing0 : float
        Initial target bearing in radians, positive left.
    distance0 : float
        Initial distance in metres, > 0; ``inf`` (default) keeps the target at infinity, so only
        turning changes its bearing.
    camera : camera.Intrinsics
        Projection; default the Q1's 640 x 480 camera.
    camera_hz : float
        Frame rate, > 0.
    delay : float
        Latency from frame to command in seconds, >= 0.
    duration : float
        Simulated time in seconds, >= 0.
    stop_distance : float
        End the run when the distance falls to this (metres), >= 0.
    ball_radius : float
        Target radius in metres, for the blob area ``pi * (fx * r / d)**2`` pixels; default the
        course's ball (``sim.BALL_RADIUS``, not imported here: sim loads MuJoCo).

    Returns
    -------
    HeadingRun
    """
    if not callable(controller):
        raise TypeError(f"controller must be callable Target | None -> Twist, got {controller!r}")
    bearing0 = real_number("bearing0", bearing0)
    distance0 = real_number("distance0", distance0, minimum=0, strict=True, allow_inf=True)
    period = 1.0 / real_number("camera_hz", camera_hz, minimum=0, strict=True)
    delay = real_number("delay", delay, minimum=0)
    frames = int(round(real_number("duration", duration, minimum=0) / period)) + 1
    stop_distance = real_number("stop_distance", stop_distance, minimum=0)
    ball_radius = real_number("ball_radius", ball_radius, minimum=0)

    far = math.isinf(distance0)
    goal = (0.0, 0.0) if far else (distance0 * math.cos(bearing0), distance0 * math.sin(bearing0))
    pose = [0.0, 0.0, 0.0]  # x, y (m), heading (rad)
    command = Twist(0.0, 0.0)
    pending = deque()
    now = 0.0

    def move(until):
        nonlocal now
        span = until - now
        if span <= 0:
            return
        x, y, heading = pose
        v, w = command.linear_x, command.angular_z
        if abs(w) * span < 1e-12:
            x += v * span * math.cos(heading)
            y += v * span * math.sin(heading)
        else:  # exact arc of a unicycle at constant v, w
            x += v / w * (math.sin(heading + w * span) - math.sin(heading))
            y -= v / w * (math.cos(heading + w * span) - math.cos(heading))
        pose[:] = [x, y, heading + w * span]
        now = until

    columns = {key: [] for key in ("t", "bearing", "distance", "target_x", "linear_x", "angular_z")}
    reached = False
    for k in range(frames):
        t_k = k * period
        while pending and pending[0][0] <= t_k:
            when, next_command = pending.popleft()
            move(when)
            command = next_command
        move(t_k)
        x, y, heading = pose
        if far:
            beta, dist = wrap_angle(bearing0 - heading), math.inf
        else:
            beta = wrap_angle(math.atan2(goal[1] - y, goal[0] - x) - heading)
            dist = math.hypot(goal[0] - x, goal[1] - y)
        column = pixel_of_bearing(beta, camera) if abs(beta) < math.pi / 2 else math.nan
        visible = -0.5 <= column <= camera.width - 0.5
        columns["t"].append(t_k)
        columns["bearing"].append(beta)
        columns["distance"].append(dist)
        columns["target_x"].append(column if visible else math.nan)
        if dist <= stop_distance:
            reached = True
            columns["linear_x"].append(0.0)
            columns["angular_z"].append(0.0)
            break
        area = 0.0 if far else math.pi * (camera.fx * ball_radius / dist) ** 2
        target = Target(x=column, y=camera.cy, area=area) if visible else None
        twist = controller(target)
        columns["linear_x"].append(float(twist.linear_x))
        columns["angular_z"].append(float(twist.angular_z))
        pending.append((t_k + delay, twist))
    arrays = {key: np.asarray(values, dtype=float) for key, values in columns.items()}
    return HeadingRun(reached=reached, **arrays)
