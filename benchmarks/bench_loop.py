"""How fast does the closed loop run, where does the time go, and what does the package cost?

Prints, from one run (figures are only compared within the run, never asserted):

1. The real-time factor (simulated seconds per wall-clock second) of ``loop.follow`` at 640x480
   and 320x240 with the time per frame of each stage (render, detect, control, physics, the
   episode's bookkeeping).
2. The same loop written plainly — MuJoCo's renderer, the article's detector in plain OpenCV, the
   article's P rule and the wheel formula inline, ``mj_step`` — on the same world, and the ratio
   course / plain (target: at most 1.15). Runs alternate between the two so machine load (other
   processes on the 2 cores) hits both alike, and the fastest of the repetitions is reported: load
   only ever adds time, so the minimum is the best estimate of what the loop itself costs. The
   ratio is also given in CPU time (``time.process_time``, all of this process's threads,
   llvmpipe's rendering threads included), which other processes' load barely changes.
3. What multisample anti-aliasing would cost: both loops again with ``offsamples = 4`` (MuJoCo's
   default; the arena ships with ``offsamples = 0`` because software rendering pays for each
   sample, and the detector does not need smooth edges).

Run: ``.venv/bin/python benchmarks/bench_loop.py`` (``--quick`` for one short repetition).
"""

import argparse
import statistics
import time

import article
import cv2
import numpy as np

from q1course import loop, sim

mujoco = sim.mujoco  # imported by q1course.sim after it chose the GL backend

STAGES = ("render", "detect", "control", "physics", "bookkeeping")


def plain_detector(rgb):
    return article.detector(rgb, cv2.COLOR_RGB2HSV)


def plain_loop(world, seconds, camera_hz=30.0):
    """Render + detect + P control + mj_step, no package code in the loop; returns stage seconds."""
    model, data = world.model, world.data
    renderer = mujoco.Renderer(model, world.height, world.width)
    try:
        camera = model.camera("q1_camera").id
        motors = [model.actuator("left_wheel_motor").id, model.actuator("right_wheel_motor").id]
        r, b, limit = world.wheel_radius, world.track_width, world.max_wheel_speed
        renderer.update_scene(data, camera=camera)
        renderer.render()  # the first render creates the GL context: not part of the loop
        per_frame = 1.0 / (camera_hz * model.opt.timestep)
        kp, center, tolerance = 0.01 * 640 / world.width, world.width / 2, 30 * world.width / 640
        omega, v = 0.0, 0.0
        stages = dict.fromkeys(STAGES, 0.0)
        done = 0
        clock = time.perf_counter
        for k in range(int(round(seconds * camera_hz))):
            t0 = clock()
            renderer.update_scene(data, camera=camera)
            rgb = renderer.render()
            t1 = clock()
            found = plain_detector(rgb)
            t2 = clock()
            if found is not None:
                error = center - found[0]
                omega = min(max(kp * error, -1.0), 1.0)
                v = 0.2 if abs(error) < tolerance else 0.05
            else:
                omega, v = 0.5, 0.0
            left, right = (v - omega * b / 2) / r, (v + omega * b / 2) / r
            data.ctrl[motors] = np.clip([left, right], -limit, limit)
            t3 = clock()
            steps = round((k + 1) * per_frame) - done
            mujoco.mj_step(model, data, nstep=steps)
            done += steps
            t4 = clock()
            stages["render"] += t1 - t0
            stages["detect"] += t2 - t1
            stages["control"] += t3 - t2
            stages["physics"] += t4 - t3
        return stages
    finally:
        renderer.close()


def course_loop(world, seconds):
    world.render()  # create the renderer (GL context) outside the timed loop, as plain_loop does
    episode = loop.follow(world, duration=seconds)
    stages = dict(episode.stage_seconds)
    stages["bookkeeping"] += stages.pop("record")
    return stages


def _world(width, height, offsamples, seed):
    world = sim.World(seed=seed, width=width, height=height)
    if offsamples is not None:
        world.model.vis.quality.offsamples = offsamples  # read when the renderer is created
    return world


def measure(width, height, seconds, repeats, offsamples=None, seed=3):
    """Stage seconds per frame of each loop's fastest run, alternating plain / course runs."""
    frames = int(round(seconds * 30.0))
    runs = {"plain": [], "course": []}
    for repeat in range(repeats):
        order = ("plain", "course") if repeat % 2 == 0 else ("course", "plain")
        for name in order:
            with _world(width, height, offsamples, seed) as world:
                cpu = time.process_time()
                stages = (plain_loop if name == "plain" else course_loop)(world, seconds)
                cpu = time.process_time() - cpu
            runs[name].append(
                dict({key: value / frames for key, value in stages.items()}, cpu=cpu / frames)
            )
    fastest = {}
    for name, per_run in runs.items():
        totals = [sum(value for key, value in run.items() if key != "cpu") for run in per_run]
        fastest[name] = dict(
            per_run[totals.index(min(totals))],
            total=min(totals),
            cpu=statistics.median(run["cpu"] for run in per_run),
        )
    return fastest


def report(label, width, height, result, camera_hz=30.0):
    print(f"\n{label}: {width}x{height}")
    print(
        f"  {'loop':7s} {'real-time x':>11s} {'frame ms':>9s}  "
        + "  ".join(f"{s:>11s}" for s in STAGES)
    )
    for name in ("course", "plain"):
        stages = result[name]
        rtf = 1.0 / (camera_hz * stages["total"])
        print(
            f"  {name:7s} {rtf:11.2f} {1000 * stages['total']:9.2f}  "
            + "  ".join(f"{1000 * stages.get(s, 0.0):8.2f} ms" for s in STAGES)
        )
    ratio = result["course"]["total"] / result["plain"]["total"]
    cpu_ratio = result["course"]["cpu"] / result["plain"]["cpu"]
    print(
        f"  overhead course / plain: wall time {ratio:.3f} (fastest runs), "
        f"CPU time {cpu_ratio:.3f} (medians; CPU ms per frame "
        f"{1000 * result['course']['cpu']:.2f} vs {1000 * result['plain']['cpu']:.2f})"
        f" — target <= 1.15"
    )
    return ratio


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="two 2 s repetitions per loop and size"
    )
    args = parser.parse_args()
    seconds, repeats = (2.0, 2) if args.quick else (2.0, 9)
    print(
        f"each run: {seconds:g} simulated s at 30 Hz, static scenario seed 3; "
        f"fastest of {repeats} runs per loop"
    )
    for offsamples, label in (
        (None, "as shipped (offsamples = 0, no MSAA)"),
        (4, "offsamples = 4 (MSAA 4x)"),
    ):
        for width, height in ((640, 480), (320, 240)):
            report(label, width, height, measure(width, height, seconds, repeats, offsamples))


if __name__ == "__main__":
    main()
