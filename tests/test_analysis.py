"""q1course.analysis against closed forms for L = K exp(-tau s) / s and its sampled version."""

import math

import control as ct
import numpy as np
import pytest

from q1course import analysis
from q1course.camera import Q1_CAMERA, pixel_of_bearing
from q1course.controller import PController

FX = Q1_CAMERA.fx
REL = 0.02  # the tolerance against closed forms


def test_article_gain_in_this_camera():
    assert FX == pytest.approx(240 / math.tan(math.radians(48.8) / 2))
    assert FX == pytest.approx(529.08, abs=0.01)
    loop = analysis.heading_loop(0.01, FX)
    assert ct.poles(ct.feedback(loop, 1)) == pytest.approx([-0.01 * FX])  # time constant 1/K


STABLE_CASES = [
    (kp, delay)
    for kp in (0.005, 0.01, 0.02, 0.04)
    for delay in (0.01, 1 / 30, 0.06, 0.1)
    if kp * FX * delay < math.pi / 2 * 0.95
]  # (0.04, 0.1) is unstable: no margins to compare


@pytest.mark.parametrize("kp, delay", STABLE_CASES)
def test_margins_match_closed_forms(kp, delay):
    gain = kp * FX
    m = analysis.margins(kp, FX, delay)
    assert m.crossover_rad_s == pytest.approx(gain, rel=REL)
    assert m.phase_margin_deg == pytest.approx(90 - gain * delay * 180 / math.pi, rel=REL, abs=0.5)
    assert m.gain_margin == pytest.approx(math.pi / (2 * gain * delay), rel=REL)
    assert m.phase_crossover_rad_s == pytest.approx(math.pi / (2 * delay), rel=REL)
    assert m.delay_margin_s == pytest.approx(math.pi / (2 * gain) - delay, rel=REL)


def test_no_delay_is_a_pure_integrator():
    m = analysis.margins(0.01, FX)
    assert m.phase_margin_deg == pytest.approx(90)
    assert math.isinf(m.gain_margin)
    assert m.crossover_rad_s == pytest.approx(0.01 * FX)
    assert math.isinf(analysis.max_stable_kp(FX, 0.0))


@pytest.mark.parametrize("delay", [0.005, 1 / 30, 0.0433, 0.1, 0.3])
def test_max_stable_kp_matches_closed_form_and_poles(delay):
    kp_max = analysis.max_stable_kp(FX, delay)
    assert kp_max * FX == pytest.approx(math.pi / (2 * delay), rel=REL)
    # The Padé model's own closed-loop poles cross the imaginary axis there.
    assert max(ct.poles(analysis.closed_loop(0.97 * kp_max, FX, delay)).real) < 0
    assert max(ct.poles(analysis.closed_loop(1.03 * kp_max, FX, delay)).real) > 0


def test_closed_loop_step_has_unit_dc_gain_and_first_order_shape():
    info = ct.step_info(analysis.closed_loop(0.01, FX), timepts=np.linspace(0, 3, 30001))
    tau = 1 / (0.01 * FX)
    assert info["SteadyStateValue"] == pytest.approx(1.0)
    assert info["RiseTime"] == pytest.approx(math.log(9) * tau, rel=0.002)  # 10 % -> 90 %
    assert info["SettlingTime"] == pytest.approx(math.log(50) * tau, rel=0.002)
    assert info["Overshoot"] == pytest.approx(0.0, abs=1e-6)


def test_sampled_loop_without_delay_is_zoh_integrator():
    kp, hz = 0.02, 30.0
    loop = analysis.sampled_heading_loop(kp, FX, hz)
    assert loop.dt == pytest.approx(1 / hz)
    expected = ct.tf([kp * FX / hz], [1, -1], 1 / hz)
    z = np.exp(1j * np.array([0.3, 1.0, 2.5]))
    assert loop(z) == pytest.approx(expected(z))


@pytest.mark.parametrize("hz", [15.0, 30.0, 60.0])
def test_sampled_stability_limit_is_k_ts_below_2(hz):
    kp_max = analysis.max_stable_kp_sampled(FX, hz)
    assert kp_max * FX / hz == pytest.approx(2.0, rel=REL)
    for factor, stable in ((0.97, True), (1.03, False)):
        poles = ct.poles(ct.feedback(analysis.sampled_heading_loop(factor * kp_max, FX, hz), 1))
        assert (max(abs(poles)) < 1) == stable


@pytest.mark.parametrize("frames, limit", [(1, 1.0), (2, 2 * math.sin(math.pi / 10))])
def test_sampled_stability_limit_with_whole_frame_delay(frames, limit):
    # z^(d+1) - z^d + K Ts = 0: d = 1 -> K Ts < 1; d = 2 -> K Ts < 2 sin(pi/10) (Jury / root locus).
    kp_max = analysis.max_stable_kp_sampled(FX, 30.0, frames)
    assert kp_max * FX / 30.0 == pytest.approx(limit, rel=REL)


def test_sampled_margins_at_nyquist():
    m = analysis.margins_of(analysis.sampled_heading_loop(0.01, FX, 30.0))
    assert m.gain_margin == pytest.approx(2 / (0.01 * FX / 30.0))
    assert m.phase_crossover_rad_s == pytest.approx(30.0 * math.pi)
    # |K Ts / (e^{jwT} - 1)| = 1 at w = (2 / T) asin(K T / 2); phase -90 - wT/2 degrees.
    w = 2 * 30.0 * math.asin(0.01 * FX / 30.0 / 2)
    assert m.crossover_rad_s == pytest.approx(w, rel=1e-3)
    assert m.phase_margin_deg == pytest.approx(90 - math.degrees(w / 30.0 / 2), rel=1e-3)


def test_sampled_approaches_continuous_at_high_rate():
    delay = 0.05
    hz = 1000.0
    sampled = analysis.max_stable_kp_sampled(FX, hz, delay * hz)
    assert sampled == pytest.approx(analysis.max_stable_kp(FX, delay + 0.5 / hz), rel=REL)
    assert analysis.equivalent_delay(hz, delay * hz) == pytest.approx(delay + 0.5 / hz)


@pytest.mark.parametrize("delay_frames", [0, 0.3, 1, 1.3, 2.7])
def test_fractional_delay_model_matches_nonlinear_simulation(delay_frames):
    """The exact sampled model vs an independent event-driven simulation of the real controller."""
    hz, kp = 30.0, 0.012
    beta0 = 0.02  # 10.6 px: no clamp, tan(beta) ~ beta to 0.01 %
    controller = PController(kp=kp, image_center_x=Q1_CAMERA.cx, max_angular=10.0)
    run = analysis.simulate_heading(
        controller, beta0, camera_hz=hz, delay=delay_frames / hz, duration=1.5
    )
    loop = analysis.sampled_heading_loop(kp, FX, hz, delay_frames)
    response = ct.step_response(ct.feedback(loop, 1), run.t)
    predicted = beta0 * (1 - np.asarray(response.outputs))  # error = step - heading
    assert run.bearing == pytest.approx(predicted, abs=beta0 * 0.003)


def test_simulation_continuous_limit_is_exponential():
    kp, beta0 = 0.01, 0.01
    controller = PController(kp=kp, image_center_x=Q1_CAMERA.cx)
    run = analysis.simulate_heading(controller, beta0, camera_hz=2000.0, duration=0.6)
    assert run.bearing == pytest.approx(beta0 * np.exp(-kp * FX * run.t), abs=beta0 * 0.005)


def test_clamp_turns_a_200px_error_at_constant_rate():
    kp = 0.01
    controller = PController(kp=kp, image_center_x=Q1_CAMERA.cx)
    beta0 = math.atan(200 / FX)  # 200 px left of the axis
    run = analysis.simulate_heading(controller, beta0, camera_hz=2000.0, duration=1.0)
    error = FX * np.tan(run.bearing)
    saturated = error > 100  # kp * error > 1 rad/s
    assert np.all(run.angular_z[saturated] == 1.0)
    t_clamp = (beta0 - math.atan(100 / FX)) / 1.0  # turning at 1 rad/s
    t_100 = run.t[np.argmax(error <= 100)]
    assert t_100 == pytest.approx(t_clamp, abs=2e-3)
    # Then the linear part: ~exponential from 100 px with rate K (small-angle).
    t_30 = run.t[np.argmax(error < 30)]
    assert t_30 == pytest.approx(t_clamp + math.log(100 / 30) / (kp * FX), rel=0.03)
    # Forward speed: slow outside the dead-band, fast inside.
    assert np.all(run.linear_x[error >= 30] == 0.05)
    assert np.all(run.linear_x[error < 30] == 0.2)


def test_simulation_sampled_recursion_at_30hz():
    """At 30 Hz with no delay: beta[k+1] = beta[k] - Ts * omega[k], omega from the article's rule."""
    controller = PController()
    run = analysis.simulate_heading(controller, 0.5, camera_hz=30.0, duration=1.0)
    beta = 0.5
    for k in range(len(run.t)):
        assert run.bearing[k] == pytest.approx(beta, abs=1e-12)
        x = pixel_of_bearing(beta)
        omega = min(max(0.01 * (320 - x), -1.0), 1.0)
        beta -= omega / 30.0


def test_simulation_driving_towards_target():
    # Straight ahead: distance falls at v_fast until the stop distance.
    # (image_center_x = the optical axis: the article's 320 would steer 0.5 px off it)
    centred = PController(image_center_x=Q1_CAMERA.cx)
    run = analysis.simulate_heading(centred, 0.0, distance0=2.0, duration=20.0, stop_distance=0.2)
    assert run.reached
    assert run.t[-1] == pytest.approx((2.0 - 0.2) / 0.2, abs=1 / 30 + 1e-9)
    assert np.all(np.abs(run.bearing) < 1e-12)
    # Not steering while driving past at an offset: beta = atan(y0 / (x0 - v t)), which grows
    # like d(beta)/dt = v sin(beta) / d as the target gets close.
    straight = PController(kp=1e-12, center_tolerance=1000, on_lost="stop")  # v_fast, no turning
    beta0 = 0.05
    run = analysis.simulate_heading(straight, beta0, distance0=2.0, duration=12.0)
    x0, y0 = 2.0 * math.cos(beta0), 2.0 * math.sin(beta0)
    ahead = x0 - 0.2 * run.t
    visible = np.isfinite(run.target_x)
    assert visible[0] and not visible[-1]  # it leaves the field of view near the target
    expected = np.arctan2(y0, ahead)
    assert run.bearing[visible] == pytest.approx(expected[visible], abs=1e-6)
    assert run.distance[visible] == pytest.approx(np.hypot(ahead, y0)[visible], abs=1e-6)
    assert np.all(np.diff(run.bearing[visible]) > 0)


def test_target_behind_is_found_only_by_search():
    behind = math.pi
    search = analysis.simulate_heading(PController(), behind, duration=10.0)
    found = np.isfinite(search.target_x)
    assert found.any()
    half_fov = Q1_CAMERA.hfov / 2
    assert search.t[np.argmax(found)] == pytest.approx((math.pi - half_fov) / 0.5, abs=2 / 30)
    assert abs(search.bearing[-1]) < 0.01  # then centred by the P controller
    stop = analysis.simulate_heading(PController(on_lost="stop"), behind, duration=10.0)
    assert not np.isfinite(stop.target_x).any()
    assert stop.bearing == pytest.approx(np.full(len(stop.t), behind))


def test_recommended_kp_phase_margin():
    delay = 1 / 30 + 0.010
    for pm in (45.0, 60.0):
        kp = analysis.recommended_kp(FX, delay, pm)
        assert kp * FX == pytest.approx(math.radians(90 - pm) / delay, rel=REL)  # closed form
        assert analysis.margins(kp, FX, delay).phase_margin_deg == pytest.approx(pm, abs=0.1)
        sampled = analysis.recommended_kp(FX, delay, pm, camera_hz=30.0)
        m = analysis.margins_of(analysis.sampled_heading_loop(sampled, FX, 30.0, delay * 30.0))
        assert m.phase_margin_deg == pytest.approx(pm, abs=0.1)
        # ZOH adds about half a frame of lag, so the sampled model is close to the continuous one at delay + Ts/2.
        assert sampled == pytest.approx(analysis.recommended_kp(FX, delay + 1 / 60, pm), rel=0.05)
    assert math.isinf(analysis.recommended_kp(FX, 0.0))


@pytest.mark.parametrize(
    "call, word",
    [
        (lambda: analysis.heading_loop(-0.01, FX), "kp"),
        (lambda: analysis.heading_loop(0.01, 0), "fx"),
        (lambda: analysis.heading_loop(0.01, FX, -0.1), "delay"),
        (lambda: analysis.heading_loop(0.01, FX, math.nan), "delay"),
        (lambda: analysis.heading_loop(0.01, FX, 0.1, 0), "pade_order"),
        (lambda: analysis.sampled_heading_loop(0.01, FX, 0), "camera_hz"),
        (lambda: analysis.sampled_heading_loop(0.01, FX, 30, -1), "delay_frames"),
        (lambda: analysis.recommended_kp(FX, 0.04, 90), "min_phase_margin_deg"),
        (lambda: analysis.recommended_kp(FX, 0.04, -5), "min_phase_margin_deg"),
        (lambda: analysis.simulate_heading(PController(), 0.1, distance0=0), "distance0"),
    ],
)
def test_bad_input_raises_value_error(call, word):
    with pytest.raises(ValueError, match=word):
        call()


def test_margins_of_needs_a_system():
    with pytest.raises(TypeError, match="loop"):
        analysis.margins_of([1, 2])
    with pytest.raises(TypeError, match="controller"):
        analysis.simulate_heading(None, 0.1)


# --- Gain margin against closed-loop poles (many phase crossings: long delays) -------------------


def _largest_pole(loop):
    return float(np.max(np.abs(ct.poles(ct.feedback(loop, 1)))))


def _bisect_sampled_limit(fx, hz, frames):
    """Largest kp with all closed-loop poles inside the unit circle, by bisection on the poles.

    The delayed ZOH integrator is stable on (0, K_max) and unstable above. (With a fraction of a
    frame of delay K_max * Ts can exceed 2: 0.3 frames gives z^2 + (0.7 K Ts - 1) z + 0.3 K Ts,
    stable up to K Ts = 1 / 0.3.) So the upper end is found by doubling.
    """
    low, high = 1e-6 / fx, 2.0 * hz / fx
    assert _largest_pole(analysis.sampled_heading_loop(low, fx, hz, frames)) < 1
    while _largest_pole(analysis.sampled_heading_loop(high, fx, hz, frames)) < 1:
        low, high = high, 2 * high
    for _ in range(60):
        middle = 0.5 * (low + high)
        if _largest_pole(analysis.sampled_heading_loop(middle, fx, hz, frames)) < 1:
            low = middle
        else:
            high = middle
    return low


DELAY_FRAMES = [0, 1, 2, 3, 5, 8, 10, 12, 14, 15, 16, 18, 19, 20, 22, 24, 26, 28, 30]


@pytest.mark.parametrize("frames", DELAY_FRAMES + [0.3, 2.7, 9.5, 19.5, 29.9])
@pytest.mark.parametrize("kp", [0.001, 0.003, 0.01, 0.03])
def test_sampled_gain_margin_above_one_exactly_when_poles_inside_unit_circle(kp, frames):
    loop = analysis.sampled_heading_loop(kp, FX, 30.0, frames)
    largest = _largest_pole(loop)
    assert abs(largest - 1) > 1e-6  # no case sits on the boundary
    m = analysis.margins_of(loop)
    assert (m.gain_margin > 1) == (largest < 1)
    # And the margin is where the poles reach the unit circle: just inside below it, outside above.
    assert (
        _largest_pole(analysis.sampled_heading_loop(0.99 * m.gain_margin * kp, FX, 30.0, frames))
        < 1
    )
    assert (
        _largest_pole(analysis.sampled_heading_loop(1.01 * m.gain_margin * kp, FX, 30.0, frames))
        > 1
    )


@pytest.mark.parametrize("frames", [20, 24])
def test_article_gain_with_long_delay_is_reported_unstable(frames):
    # The reported bug: kp = 0.01 at 20 / 24 frames has a pole at |z| ~ 1.03, yet GM came out 2.16 / 1.81.
    loop = analysis.sampled_heading_loop(0.01, FX, 30.0, frames)
    assert _largest_pole(loop) > 1.02
    limit = 2 * math.sin(math.pi / (2 * (2 * frames + 1)))  # closed form for K * Ts
    m = analysis.margins_of(loop)
    assert m.gain_margin == pytest.approx(limit / (0.01 * FX / 30.0), rel=REL)
    assert m.gain_margin < 1
    # -180 degrees at the first crossing: w T (N + 1/2) = pi / 2.
    assert m.phase_crossover_rad_s == pytest.approx(30.0 * math.pi / (2 * frames + 1), rel=REL)


@pytest.mark.parametrize("frames", DELAY_FRAMES)
def test_max_stable_kp_sampled_closed_form_and_bisection(frames):
    hz = 30.0
    kp_max = analysis.max_stable_kp_sampled(FX, hz, frames)
    # z^(N+1) - z^N + K Ts = 0 meets |z| = 1 first at K Ts = 2 sin(pi / (2 (2N + 1))).
    assert kp_max * FX / hz == pytest.approx(
        2 * math.sin(math.pi / (2 * (2 * frames + 1))), rel=REL
    )
    assert kp_max == pytest.approx(_bisect_sampled_limit(FX, hz, frames), rel=REL)


@pytest.mark.parametrize("frames", [0.3, 1.3, 2.7, 9.5, 19.5, 29.9])
def test_max_stable_kp_sampled_fractional_delay_matches_bisection(frames):
    assert analysis.max_stable_kp_sampled(FX, 30.0, frames) == pytest.approx(
        _bisect_sampled_limit(FX, 30.0, frames), rel=REL
    )


@pytest.mark.parametrize("delay", [0.01, 0.05, 0.1, 0.3, 1.0])
@pytest.mark.parametrize("kp", [0.002, 0.01, 0.03, 0.1])
def test_continuous_gain_margin_above_one_exactly_when_poles_in_left_half_plane(kp, delay):
    for order in (3, 6):
        loop = analysis.heading_loop(kp, FX, delay, order)
        rightmost = max(ct.poles(ct.feedback(loop, 1)).real)
        assert abs(rightmost) > 1e-6
        assert (analysis.margins_of(loop).gain_margin > 1) == (rightmost < 0)


def test_gain_margin_of_a_loop_that_lower_gain_cannot_stabilise():
    # L = k / (s - 1): closed-loop pole at 1 - k, stable exactly for k > 1 (no upper limit).
    assert math.isinf(analysis.margins_of(ct.tf([2.0], [1.0, -1.0])).gain_margin)
    assert math.isnan(analysis.margins_of(ct.tf([0.5], [1.0, -1.0])).gain_margin)
    # State space is accepted too (same loop as the article's sampled integrator at 20 frames).
    loop = analysis.sampled_heading_loop(0.01, FX, 30.0, 20)
    assert analysis.margins_of(ct.ss(loop)).gain_margin == pytest.approx(
        analysis.margins_of(loop).gain_margin, rel=1e-6
    )


@pytest.mark.parametrize("fraction, limit", [(0.3, 1 / 0.3), (0.7, 1 / 0.7)])
def test_sampled_limit_with_a_fraction_of_a_frame(fraction, limit):
    # z^2 + ((1 - f) K Ts - 1) z + f K Ts (Jury: f K Ts < 1 and (1 - 2 f) K Ts < 2): f = 0.3 is
    # stable beyond K Ts = 2, up to 1 / 0.3.
    kp_max = analysis.max_stable_kp_sampled(FX, 30.0, fraction)
    assert kp_max * FX / 30.0 == pytest.approx(limit, rel=REL)
    # recommended_kp searches up to that limit, not to K Ts = 2: a low margin asks for more than 2.
    kp = analysis.recommended_kp(FX, fraction / 30.0, 15.0, camera_hz=30.0)
    m = analysis.margins_of(analysis.sampled_heading_loop(kp, FX, 30.0, fraction))
    assert m.phase_margin_deg == pytest.approx(15.0, abs=0.1)
    assert m.gain_margin > 1


def test_gain_margin_on_the_boundary_is_one():
    # K Ts = 2 exactly: closed-loop pole at z = -1, neither stable nor unstable by a margin.
    loop = ct.tf([2.0], [1.0, -1.0], 1 / 30)
    assert max(abs(ct.poles(ct.feedback(loop, 1)))) == pytest.approx(1.0)
    assert analysis.margins_of(loop).gain_margin == pytest.approx(1.0)


def test_gain_margin_is_continuous_through_the_stability_limit():
    # Lesson 4 finds the critical latency with a root finder on gain_margin - 1: there must be no
    # gap (nan) or jump where the largest pole crosses |z| = 1.
    from scipy.optimize import brentq

    def margin(frames):
        return analysis.margins_of(
            analysis.sampled_heading_loop(0.02, FX / 2, 30.0, frames)
        ).gain_margin

    frames = brentq(lambda d: margin(d) - 1, 2, 14, xtol=1e-12)
    assert _largest_pole(
        analysis.sampled_heading_loop(0.02, FX / 2, 30.0, frames)
    ) == pytest.approx(1.0, abs=1e-6)
    assert _largest_pole(analysis.sampled_heading_loop(0.02, FX / 2, 30.0, frames - 0.01)) < 1
    assert _largest_pole(analysis.sampled_heading_loop(0.02, FX / 2, 30.0, frames + 0.01)) > 1
    grid = np.linspace(frames - 1e-6, frames + 1e-6, 21)
    values = np.array([margin(d) for d in grid])
    assert np.all(np.isfinite(values)) and np.all(np.diff(values) < 0)
