"""Checks for the article's troubleshooting table, the ones that apply to the simulated Q1.

Each check answers one question with a :class:`Finding` (``ok`` and a line saying why):

* :func:`check_model` — "the simulated robot jitters or flips": every moving body has a mass,
  an inertia that fits its size, and the physics step resolves the contacts' time constant;
* :func:`check_gain` — the same symptom from the controller: ``kp`` against lesson 3's stable
  limit for the loop's frame rate and latency;
* :func:`trace_command` — "commands are sent but the robot does not move": each stage's output in
  a recorded :class:`~q1course.loop.Episode` (target, command, wheel speeds, motion), and the
  first stage where the chain breaks;
* :func:`frame_budget` — "camera images late or missing": the loop's measured cost per frame
  against the camera's frame period (lesson 6 profiles this in depth).

``q1course doctor`` runs :func:`doctor_checks` (the shipped model and the article's gain).
"""

import math
from dataclasses import dataclass

import numpy as np

from q1course import analysis
from q1course.camera import Q1_CAMERA

MIN_MASS = 1e-3
"""Smallest mass (kg) a moving body may have: a gram."""
MIN_INERTIA_RATIO = 0.02
"""Smallest principal inertia of a moving body as a fraction of ``mass * radius**2``, its size.

A solid body's inertia about any axis is a sizeable fraction of ``m r²`` (a solid sphere 0.4,
a thin rod 0.08; the Q1's parts 0.13-0.4); far less means the numbers are wrong, not the body.
"""
STEPS_PER_CONTACT = 2
"""The physics step must be at most the contact time constant (``solref``) over this.

MuJoCo's documentation asks for a time constant of at least twice the timestep; below that
MuJoCo quietly raises it to twice the step, so contacts are softer than the model says.
"""


@dataclass(frozen=True)
class Finding:
    """One check's verdict: which check, whether it passed, and the measured numbers."""

    check: str
    ok: bool
    detail: str

    def __str__(self):
        return f"{'PASS' if self.ok else 'FAIL'}  {self.check}: {self.detail}"


def _moving_bodies(model):
    """Ids of bodies that move (have degrees of freedom of their own or via a parent)."""
    return [b for b in range(1, model.nbody) if model.body_dofnum[b] > 0]


def check_model(model, camera_hz=30.0):
    """Mass, inertia and timestep checks of a MuJoCo model (e.g. ``world.model``).

    Parameters
    ----------
    model : mujoco.MjModel
    camera_hz : float
        The loop's frame rate (frames/s): the physics should take several steps per frame.

    Returns
    -------
    list of Finding
    """
    import mujoco

    light, flat = [], []
    for body in _moving_bodies(model):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f"body {body}"
        mass = float(model.body_mass[body])
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
        radius = max((float(model.geom_rbound[g]) for g in geoms), default=0.0)
        # A hinge's armature (rotor inertia) adds to the body's inertia about that joint.
        armature = max(
            (
                float(model.dof_armature[d])
                for d in range(model.nv)
                if model.dof_bodyid[d] == body
                and model.jnt_type[model.dof_jntid[d]] == mujoco.mjtJoint.mjJNT_HINGE
            ),
            default=0.0,
        )
        if mass < MIN_MASS:
            light.append(f"{name} {mass:.2g} kg")
        size = mass * radius**2
        inertia = float(model.body_inertia[body].min()) + armature
        if size > 0 and inertia < MIN_INERTIA_RATIO * size:
            flat.append(
                f"{name} {inertia:.1e} kg m² (< {MIN_INERTIA_RATIO:g} x m r² = "
                f"{MIN_INERTIA_RATIO * size:.1e})"
            )
    moving = len(_moving_bodies(model))
    findings = [
        Finding(
            "masses",
            not light,
            f"{moving} moving bodies, all >= {MIN_MASS * 1000:g} g"
            if not light
            else "too light: " + ", ".join(light),
        ),
        Finding(
            "inertias",
            not flat,
            "every moving body's inertia fits its mass and size"
            if not flat
            else "near zero: " + ", ".join(flat),
        ),
    ]
    timestep = float(model.opt.timestep)
    contact = float(np.min(model.geom_solref[:, 0]))
    findings.append(
        Finding(
            "timestep",
            timestep <= contact / STEPS_PER_CONTACT + 1e-12,
            f"{1000 * timestep:.3g} ms step, stiffest contact time constant "
            f"{1000 * contact:.3g} ms "
            f"(the step should be at most 1/{STEPS_PER_CONTACT} of it)",
        )
    )
    per_frame = 1 / (camera_hz * timestep)
    findings.append(
        Finding(
            "steps per camera frame",
            per_frame >= 4,
            f"{per_frame:.1f} physics steps per frame at {camera_hz:g} Hz",
        )
    )
    return findings


def check_gain(kp, fx=Q1_CAMERA.fx, camera_hz=30.0, latency_frames=1.3):
    """``kp`` (rad/s per pixel) against lesson 3's stable limit of the sampled heading loop.

    Fails above the stable limit; passes with a note when above the 60° phase-margin
    recommendation but still stable.
    """
    limit = analysis.max_stable_kp_sampled(fx, camera_hz, latency_frames)
    recommended = analysis.recommended_kp(fx, latency_frames / camera_hz, 60, camera_hz=camera_hz)
    ratio = kp / limit
    note = (
        "unstable: the heading oscillates (lower kp)"
        if ratio >= 1
        else "stable, little margin"
        if kp > recommended
        else "stable with >= 60° phase margin"
    )
    return Finding(
        "gain",
        ratio < 1,
        f"kp = {kp:.4g} is {ratio:.2f} x the stable limit {limit:.4f} "
        f"(fx {fx:.0f} px, {camera_hz:g} Hz, {latency_frames:g} frames latency; "
        f"recommended <= {recommended:.4f}): {note}",
    )


def jitter(episode):
    """How jerky the robot's turning is: RMS change of its yaw rate from frame to frame (rad/s).

    Ground truth from the episode's poses; the shipped Q1 following a ball stays well below
    0.1 rad/s, a model that jitters is more than ten times that.
    """
    if episode.frames < 3:
        return 0.0
    rate = np.diff(np.unwrap(episode.robot_yaw)) / np.diff(episode.time)
    return float(np.sqrt(np.mean(np.diff(rate) ** 2)))


def trace_command(episode, wheel_radius, track_width, moving=0.01):
    """Follow the command down the loop's stages in a recorded episode.

    Parameters
    ----------
    episode : loop.Episode
    wheel_radius, track_width : float
        The robot's (``world.wheel_radius``, ``world.track_width``), metres.
    moving : float
        Speed (m/s) above which the robot counts as moving.

    Returns
    -------
    (list of dict, str)
        One row per stage with the share of frames where it did its job, and a verdict naming
        the first stage where the chain breaks (or that it does not).
    """
    from q1course.controller import Twist
    from q1course.loop import wheel_speeds

    speed = np.zeros(episode.frames)
    if episode.frames > 1:
        step = np.hypot(np.diff(episode.robot_x), np.diff(episode.robot_y)) / np.diff(episode.time)
        speed[:-1] = step
        speed[-1] = step[-1]
    # The speeds the kinematics ask for, one frame later (what the wheels get after a frame).
    asked = np.array(
        [
            wheel_speeds(Twist(v, w), wheel_radius, track_width)
            for v, w in zip(episode.linear_x, episode.angular_z)
        ]
    ).reshape(-1, 2)
    got = np.stack([episode.wheel_left, episode.wheel_right], axis=1)
    commanded = (episode.linear_x != 0) | (episode.angular_z != 0)
    as_asked = np.all(np.abs(got - asked) <= 0.05 * np.abs(asked) + 1e-6, axis=1)
    stages = [
        ("detector: target seen", ~episode.lost),
        ("/cmd_vel to the wheels (after any safety layer): not zero", commanded),
        ("wheels: the speed the command asks for", commanded & as_asked),
        (f"robot: moving faster than {moving:g} m/s", speed > moving),
    ]
    rows = [
        {
            "stage": name,
            "frames": f"{int(hit.sum())} / {episode.frames}",
            "share": float(hit.mean()) if episode.frames else 0.0,
        }
        for name, hit in stages
    ]
    broken = next((row["stage"] for row in rows if row["share"] < 0.05), None)
    verdict = (
        "every stage passes the command on" if broken is None else f"the chain breaks at '{broken}'"
    )
    return rows, verdict


def frame_budget(episode):
    """The loop's measured wall-clock cost per frame against the camera's frame period.

    Returns a :class:`Finding` (fails when the machine cannot keep up with ``camera_hz``) with
    the slowest stages; the numbers are this machine's, so they vary from run to run.
    """
    frames = max(episode.frames, 1)
    per_frame = {stage: 1000 * seconds / frames for stage, seconds in episode.stage_seconds.items()}
    cost = sum(per_frame.values())
    period = 1000 / episode.camera_hz
    top = sorted(per_frame.items(), key=lambda item: -item[1])[:2]
    return Finding(
        "frame budget",
        cost <= period,
        f"{cost:.1f} ms per frame against {period:.1f} ms between frames at "
        f"{episode.camera_hz:g} Hz, {episode.image_width}x{episode.image_height} "
        f"({', '.join(f'{s} {ms:.1f} ms' for s, ms in top)}): can hold "
        f"{1000 / cost if cost else math.inf:.0f} frames/s",
    )


def doctor_checks():
    """Shipped model and article's gain checks, ``(name, ok, detail)``, for the doctor."""
    from q1course.sim import World

    with World(seed=0, width=32, height=24) as world:
        findings = check_model(world.model)
    findings.append(check_gain(0.01))
    return [(f"model: {f.check}", f.ok, f.detail) for f in findings]
