"""Lesson 4's measurements on the closed loop: a heading step, its decay rate, success over seeds.

Theory meets simulation. :func:`step_response` turns the robot in place towards a ball a few
degrees off-axis (lesson 3's step in target bearing); :func:`decay_rate` and :func:`step_metrics`
read the time constant, rise time and overshoot off the recorded :class:`~q1course.loop.Episode`,
to compare with :mod:`q1course.analysis`. :func:`run_many` and :func:`success_row` run one
episode per seed and summarise how often and how fast the robot reaches the ball.

Built on :func:`q1course.loop.follow`; the loop knows nothing of this module.
"""

import math

import numpy as np

from q1course import sim
from q1course._checks import real_number
from q1course.controller import article_controller
from q1course.loop import follow


# --- a heading step, and how fast it decays ---------------------------------------------------
def step_response(
    world, bearing, kp=None, latency_frames=0, duration=4.0, distance=1.5, camera_hz=30.0
):
    """Turn in place towards a ball ``bearing`` radians off the camera axis: lesson 3's step response.

    Puts the robot at the origin facing +x and the ball at ``bearing`` (rad, positive left) and
    ``distance`` (m), then runs :func:`follow` with the article's controller made to turn only
    (``v_fast = v_slow = 0``), so the heading loop is measured without the approach changing it.

    Parameters
    ----------
    world : sim.World
        Any scenario but ``"moving"``; it is reset, then robot and ball are placed (and, for
        ``"distractor"``, the props around them).
    bearing : float
        Initial bearing of the ball in radians; keep it inside the field of view.
    kp : float or None
        Steering gain in rad/s per pixel; default the article's, scaled to the camera (see
        :func:`~q1course.controller.article_controller`).
    latency_frames : float
        Command latency in frames, >= 0.
    duration : float
        Simulated seconds.
    distance : float
        Ball distance in metres.
    camera_hz : float
        Frames per second.

    Returns
    -------
    Episode
    """
    if not isinstance(world, sim.World):
        raise TypeError(f"world must be a q1course.sim.World, got {type(world).__name__}")
    if world.scenario == "moving":
        raise ValueError(
            "world must hold a resting ball (scenario 'static', 'behind' or 'distractor'), "
            "got scenario 'moving', whose ball follows its path"
        )
    bearing = real_number("bearing", bearing)
    distance = real_number("distance", distance, minimum=0, strict=True)
    overrides = {} if kp is None else {"kp": kp}
    controller = article_controller(world.intrinsics, v_fast=0.0, v_slow=0.0, **overrides)
    world.reset()
    world.place_robot(0.0, 0.0, 0.0)
    world.place_ball(distance * math.cos(bearing), distance * math.sin(bearing))
    if world.scenario == "distractor":
        world.place_distractors()  # around the new pose, not where reset() put them
    return follow(
        world,
        controller=controller,
        duration=duration,
        camera_hz=camera_hz,
        latency_frames=latency_frames,
    )


def decay_rate(time, signal, floor=1e-3, ceiling=math.inf):
    """Exponential rate ``sigma`` (1/s) of a signal's envelope: ``|signal| ~ exp(sigma * t)``.

    Negative decays (``-1 / sigma`` is the time constant), positive grows (unstable). For an
    oscillating signal the envelope is the peak ``|signal|`` of each whole half-cycle between zero
    crossings; for a monotone one (fewer than three whole half-cycles) it is ``|signal|`` itself.
    ``log(envelope)`` is fitted by least squares against time.

    Parameters
    ----------
    time : array_like
        Times in seconds.
    signal : array_like
        The signal (e.g. :attr:`Episode.heading_error` in rad); ``NaN`` samples are dropped.
    floor, ceiling : float
        Only envelope points with ``floor < |value| < ceiling`` are fitted: below the floor lies
        pixel noise, above the ceiling the command saturates and the loop is no longer linear.

    Returns
    -------
    float
        ``sigma`` in 1/s, ``NaN`` if fewer than three points qualify.
    """
    t, x = np.asarray(time, dtype=float), np.asarray(signal, dtype=float)
    if t.shape != x.shape or t.ndim != 1:
        raise ValueError(
            f"time and signal must be 1-D arrays of the same length, got {t.shape} and {x.shape}"
        )
    keep = np.isfinite(x)
    t, x = t[keep], x[keep]
    sign = np.sign(x)
    crossings = np.flatnonzero(sign[1:] * sign[:-1] < 0) + 1
    # Whole half-cycles only: the first and last are cut off by the record's ends.
    segments = np.split(np.arange(len(x)), crossings)[1:-1]
    if len(segments) >= 3:
        peaks = [segment[np.argmax(np.abs(x[segment]))] for segment in segments]
        t, x = t[peaks], x[peaks]
    magnitude = np.abs(x)
    use = (magnitude > floor) & (magnitude < ceiling)
    if np.count_nonzero(use) < 3:
        return math.nan
    slope, _ = np.polyfit(t[use], np.log(magnitude[use]), 1)
    return float(slope)


def step_metrics(time, error):
    """Rise time and overshoot of an error decaying from a step, sampled like ``control.step_info``.

    The step's progress is ``y = 1 - error / error[0]`` (0 at the start, 1 when the error is gone).

    Parameters
    ----------
    time, error : array_like
        Times in seconds and the error (any unit, e.g. :attr:`Episode.heading_error`), with
        ``error[0]`` the step; ``NaN`` samples are dropped.

    Returns
    -------
    dict
        ``rise_time`` (s, from ``y >= 0.1`` to ``y >= 0.9``, ``NaN`` if not reached) and
        ``overshoot_pct`` (how far ``y`` passes 1, in % of the step).
    """
    t, e = np.asarray(time, dtype=float), np.asarray(error, dtype=float)
    if t.shape != e.shape or t.ndim != 1 or len(t) < 2:
        raise ValueError(
            f"time and error must be 1-D arrays of the same length >= 2, got {t.shape} and {e.shape}"
        )
    keep = np.isfinite(e)
    t, e = t[keep], e[keep]
    if len(e) == 0 or e[0] == 0:
        raise ValueError("error[0] must be a finite, non-zero step")
    y = 1 - e / e[0]
    above10, above90 = np.flatnonzero(y >= 0.1), np.flatnonzero(y >= 0.9)
    rise = float(t[above90[0]] - t[above10[0]]) if len(above90) else math.nan
    return {"rise_time": rise, "overshoot_pct": float(max(0.0, y.max() - 1) * 100)}


# --- many seeded starts ---------------------------------------------------------------------
def run_many(
    scenario, seeds, controller=None, width=320, height=240, duration=20.0, **follow_kwargs
):
    """One episode per seed of ``scenario``; returns the list of :class:`Episode`.

    Parameters
    ----------
    scenario : str
        One of :data:`q1course.sim.SCENARIOS`.
    seeds : iterable of int
        One world (and placement) per seed.
    controller : callable or None
        As for :func:`follow` (reset before each run if it has ``reset()``); default the article's
        controller scaled to ``width``.
    width, height : int
        Camera image size in pixels (320x240 renders about 3x faster than 640x480).
    duration : float
        Simulated seconds per episode.
    **follow_kwargs
        Passed to :func:`follow` (``stop_when_reached``, ``latency_frames``, ``detector`` ...).
    """
    seeds = list(seeds)
    if not seeds:
        return []
    episodes = []
    # One world, reset per seed: the same episodes as a new World(seed) each, without loading the
    # model and creating a renderer (~0.2 s) every time.
    with sim.World(seed=seeds[0], scenario=scenario, width=width, height=height) as world:
        for seed in seeds:
            world.reset(seed)
            episodes.append(
                follow(world, controller=controller, duration=duration, **follow_kwargs)
            )
    return episodes


def success_row(episodes, label=""):
    """How a set of episodes went, as one table row (a dict; times in s, distances in m, shares in %).

    Keys: ``label``, ``runs``, ``reached_pct`` (share that touched the ball), ``median_time`` and
    ``max_time`` (time to reach, over the runs that reached it), ``lost_pct`` (share of all frames
    without a target), ``mean_abs_error_px`` (mean ``|pixel error|`` over the frames with a target:
    how well the ball is kept centred), ``mean_dist_after`` and ``max_dist_after`` (robot-ball distance after first
    touching it: how closely it then stays with the ball — useful for the moving ball).
    """
    episodes = list(episodes)
    if not episodes:
        raise ValueError("episodes must hold at least one Episode, got none")
    times = [e.time_to_reach for e in episodes if e.reached]
    after = np.concatenate(
        [e.distance[e.reach_index :] for e in episodes if e.reached] or [np.array([])]
    )
    frames = sum(e.frames for e in episodes)
    errors = np.abs(np.concatenate([e.pixel_error[~e.lost] for e in episodes]))
    return {
        "label": label,
        "runs": len(episodes),
        "reached_pct": 100.0 * len(times) / len(episodes),
        "median_time": float(np.median(times)) if times else math.nan,
        "max_time": float(np.max(times)) if times else math.nan,
        "lost_pct": 100.0 * sum(e.frames_lost for e in episodes) / frames if frames else math.nan,
        "mean_abs_error_px": float(np.mean(errors)) if errors.size else math.nan,
        "mean_dist_after": float(after.mean()) if after.size else math.nan,
        "max_dist_after": float(after.max()) if after.size else math.nan,
    }
