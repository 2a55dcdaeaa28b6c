"""Lesson 6's figures in one run: where the loop's time goes, what each cut buys, and pipelining.

Prints (timings are only ever compared within this run, never asserted):

1. Per-stage median and 95th percentile (ms) of the article's loop at 160x120, 320x240 and
   640x480, and the capture-to-command latency read from the Target's stamp.
2. On the frames of a closed-loop episode at 640x480: median ms per frame of the article's plain
   pipeline (``benchmarks/article.py``) and of each ``q1course.fast`` variant, calls alternating,
   as ratios; their agreement with ``vision.find_target`` and the tracker's full-frame searches.
   Targets: tracker >= 3x faster than the article (moonshot 5x).
3. Which calls release the GIL (so that two threads can overlap them), then serial against
   pipelined loop (``latency.run_loop``): frames per second, latency, lag in frames,
   with the article's detector and a slow one (the article's at 3x the resolution), then the same
   again in a subprocess with ``LP_NUM_THREADS=1`` (llvmpipe rasterising on one core).
4. What each variant's latency buys (lesson 3's model): phase margin at the article's gain,
   largest stable and recommended kp, and the step response in the simulator with that kp.
5. The article's other items on paper: a learned detector, an accelerator, compressed images.

Run: ``.venv/bin/python benchmarks/bench_latency.py`` (``--quick`` for fewer frames).
"""

import argparse
import os
import statistics
import subprocess
import sys
import threading
import time

import article
import numpy as np

from q1course import experiments, fast, latency, sim, vision
from q1course.camera import Q1_CAMERA


def _ms(seconds):
    return 1e3 * statistics.median(seconds)


def bench_stages(frames):
    print("1. the article's loop, per stage: median / p95 ms per frame")
    header = "".join(f"{stage:>17}" for stage in latency.STAGES)
    print(f"   {'size':>9}{header}{'capture->command':>22}")
    for width, height in ((160, 120), (320, 240), (640, 480)):
        profile = latency.profile_loop(width, height, frames=frames, seed=0)
        med, p95 = profile.median_ms(), profile.p95_ms()
        cells = "".join(f"{med[s]:>9.3f} /{p95[s]:>6.2f}" for s in latency.STAGES)
        lat = profile.latency * 1e3
        print(
            f"   {width:>4}x{height:<4}{cells}"
            f"{np.median(lat):>12.2f} /{np.percentile(lat, 95):>7.2f}"
        )
    print(
        "   (latency = render + detection + control: from the stamp taken at capture; a stamp "
        "taken after detection, as the article's get_clock().now(), would show ~0)"
    )


def _episode_frames(seconds):
    with sim.World(seed=3, scenario="static", width=640, height=480) as world:
        frames, episode = latency.record_frames(world, duration=seconds)
    return frames, episode


def bench_variants(frames, repeats):
    table = fast.color_table()
    tracker = fast.Tracker()
    variants = {
        "vision.find_target": vision.find_target,
        "fast.find_target_one_range": fast.find_target_one_range,
        "fast.find_target_lut": lambda image: fast.find_target_lut(image, table),
        "fast.find_target_downscaled(2)": fast.find_target_downscaled,
        "fast.Tracker().find_target": tracker.find_target,
    }
    times = {name: [] for name in ["article (plain)", *variants]}
    order = list(times)
    for repeat in range(repeats):
        tracker.reset()
        # Each frame, every detector in turn, the order rotating: load and cache hit all alike.
        for k, image in enumerate(frames):
            shift = (repeat + k) % len(order)
            for name in order[shift:] + order[:shift]:
                detect = article.detector if name == "article (plain)" else variants[name]
                start = time.perf_counter()
                detect(image)
                times[name].append(time.perf_counter() - start)
    base = _ms(times["article (plain)"])
    print(
        f"2. detectors on {len(frames)} frames of a closed-loop episode at 640x480, "
        f"x{repeats}: median ms per frame, speed-up over the article's plain pipeline"
    )
    medians = {}
    for name in times:
        medians[name] = _ms(times[name])
        print(f"   {name:<32} {medians[name]:7.3f} ms   x{base / medians[name]:5.2f}")
    tracker.reset()
    for name, detect in variants.items():
        found = fast.agreement(detect, frames)
        print(
            f"   {name:<32} agrees: {found.agrees}  both saw the ball in {found.both_seen}/"
            f"{found.frames}, max {found.max_px:.2g} px, only article {len(found.only_reference)}"
            f", only variant {len(found.only_candidate)}"
        )
    print(
        f"   tracker: {tracker.full_searches} full-frame searches, {tracker.window_searches} "
        f"window-only, in {len(frames)} frames"
    )
    speedup = base / medians["fast.Tracker().find_target"]
    print(
        f"   target tracker >= 3x: {'met' if speedup >= 3 else 'missed'} (x{speedup:.2f}); "
        f"moonshot 5x: {'met' if speedup >= 5 else 'missed'}"
    )
    return {name: medians[name] / 1e3 for name in ("article (plain)", *variants)}


def _spins_per_second(work):
    """How fast a pure-Python thread counts while ``work()`` runs in this one (it only can if
    ``work`` releases the GIL)."""
    stop, counts = threading.Event(), []

    def spin():
        n = 0
        while not stop.is_set():
            n += 1
        counts.append(n)

    thread = threading.Thread(target=spin)
    thread.start()
    start = time.perf_counter()
    work()
    seconds = time.perf_counter() - start
    stop.set()
    thread.join()
    return counts[0] / seconds


def bench_gil():
    print(
        "3a. which calls release the GIL: a Python thread's pace during one long call, relative "
        "to its pace while this thread sleeps (> 0: released; ~0: held for the whole call)"
    )
    big = np.zeros((3000, 4000, 3), np.uint8)
    with sim.World(seed=0, width=640, height=480) as world:
        world.render()
        idle = _spins_per_second(lambda: time.sleep(0.3))
        for label, work in (
            ("World.render() (MuJoCo + llvmpipe)", world.render),
            ("World.step(2 s): one mj_step call", lambda: world.step(2.0)),
            ("vision.find_target, 4000x3000 (OpenCV)", lambda: vision.find_target(big)),
            ("sum(range(2e7)): one C call holding it", lambda: sum(range(20_000_000))),
        ):
            print(f"   {label:<40} {_spins_per_second(work) / idle:5.2f}")


def bench_pipeline(frames):
    threads = os.environ.get("LP_NUM_THREADS", "all cores")
    print(f"3. serial vs pipelined loop at 640x480, {frames} frames, LP_NUM_THREADS={threads}")
    for label, detector in (("article", vision.find_target), ("slow", latency.slow_detector(3))):
        runs = {}
        for pipelined in (False, True, False, True):  # twice each, interleaved: load drifts
            with sim.World(seed=0, width=640, height=480) as world:
                run = latency.run_loop(world, detector, frames=frames, pipelined=pipelined)
            runs.setdefault(pipelined, []).append(run)
        serial = min(runs[False], key=lambda r: r.seconds_per_frame)
        piped = min(runs[True], key=lambda r: r.seconds_per_frame)
        gain = serial.seconds_per_frame / piped.seconds_per_frame
        print(
            f"   {label:>8} detector: serial {serial.frames_per_second:6.1f} frames/s, "
            f"latency {_ms(serial.latency):6.2f} ms | pipelined "
            f"{piped.frames_per_second:6.1f} frames/s, latency {_ms(piped.latency):6.2f} ms, "
            f"+{np.median(piped.lag_frames):.0f} frame | throughput x{gain:.2f}"
        )


def bench_budget(seconds_per_detection):
    fx, hz = Q1_CAMERA.fx, 30.0
    print(
        "4. what each variant's latency buys at 30 Hz (lesson 3's sampled model; latency = "
        "detection, the render being the camera's exposure)"
    )
    print(
        f"   {'variant':<32}{'latency':>9}{'frames':>8}{'PM@article kp':>15}"
        f"{'max kp':>9}{'rec. kp':>9}   step in the simulator with rec. kp"
    )
    rows = dict(seconds_per_detection)
    rows["pipelined article (+1 frame)"] = rows["vision.find_target"] + 1 / hz
    with sim.World(seed=0, width=640, height=480) as world:
        for name, seconds in rows.items():
            b = latency.budget(fx, seconds, hz)
            episode = experiments.step_response(
                world, 0.03, kp=b.recommended_kp, latency_frames=b.delay_frames, duration=3.0
            )
            m = experiments.step_metrics(episode.time, episode.heading_error)
            print(
                f"   {name:<32}{b.latency_ms:>7.2f}ms{b.delay_frames:>8.3f}"
                f"{b.phase_margin_deg:>14.1f}°{b.max_stable_kp:>9.4f}{b.recommended_kp:>9.4f}"
                f"   rise {m['rise_time']:.2f} s, overshoot {m['overshoot_pct']:.0f} %"
            )


def bench_on_paper():
    fx, hz = Q1_CAMERA.fx, 30.0
    print("5. the article's other items, on paper (lesson 3's model, 30 Hz)")
    for label, seconds in (
        ("learned detector 20 ms (lesson 5)", 0.020),
        ("learned detector 30 ms", 0.030),
        ("same on ONNX Runtime / Jetson, 4x faster", 0.030 / 4),
        ("JPEG on the link: +8 ms encode/decode", 0.001 + 0.008),
    ):
        b = latency.budget(fx, seconds, hz)
        print(
            f"   {label:<42} {b.delay_frames:5.2f} frames: PM at article kp "
            f"{b.phase_margin_deg:5.1f}°, max kp {b.max_stable_kp:.4f}, "
            f"recommended {b.recommended_kp:.4f} rad/s/px"
        )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames and repetitions")
    parser.add_argument("--pipeline-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    frames = 30 if args.quick else 90
    if args.pipeline_only:
        bench_pipeline(frames)
        return 0
    print(
        f"bench_latency, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    bench_stages(frames)
    episode_frames, _ = _episode_frames(2.0 if args.quick else 4.0)
    seconds = bench_variants(episode_frames, 2 if args.quick else 5)
    bench_gil()
    bench_pipeline(frames)
    sys.stdout.flush()
    subprocess.run(
        [sys.executable, __file__, "--pipeline-only", *(["--quick"] if args.quick else [])],
        env={**os.environ, "LP_NUM_THREADS": "1"},
        check=True,
    )
    bench_budget({k: v for k, v in seconds.items() if k != "article (plain)"})
    bench_on_paper()
    return 0


if __name__ == "__main__":
    sys.exit(main())
