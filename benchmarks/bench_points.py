"""What a depth frame costs: render, back-project, down-sample, floor, DBSCAN, ball fit.

Prints, per image size (320x240 and 640x480) and voxel size, the median milliseconds of each
stage of :func:`q1course.points.find_ball_3d` on frames of the distractor scenario (the colour
render for the mask included, since the 3-D loop needs it too), and the whole pipeline's median
against the 33 ms of a 30 Hz frame. Medians, because other processes on the machine only ever add
time. Also prints the accuracy of the ball's centre against MuJoCo's ground truth by distance,
without and with depth noise (the lesson's figure, over more frames).

Run: ``.venv/bin/python benchmarks/bench_points.py`` (``--quick`` for fewer frames).
"""

import argparse
import math
import statistics
import time

import numpy as np

from q1course import camera, points, sim, vision

FRAME_MS = 1000 / 30


def _stages(world, voxel):
    clock = time.perf_counter
    t0 = clock()
    bgr = world.render()
    t1 = clock()
    depth = world.render_depth()
    t2 = clock()
    mask = vision.clean_mask(vision.hsv_mask(bgr))
    cloud = camera.backproject(depth, world.intrinsics)
    red = mask.astype(bool)[np.isfinite(depth) & (depth > 0)]
    t3 = clock()
    small, small_red = points.downsample(cloud, voxel, red)
    t4 = clock()
    _, floor = points.remove_floor(small)
    t5 = clock()
    labels = points.cluster(small[~floor])
    t6 = clock()
    full = np.full(len(small), points.FLOOR)
    full[~floor] = labels
    label = points.pick_ball_cluster(full, small_red)
    if label is not None:
        ball = small[(full == label) & small_red]
        if len(ball) >= 4:
            points.fit_sphere(ball, sim.BALL_RADIUS)
    t7 = clock()
    return {
        "colour render": t1 - t0,
        "depth render": t2 - t1,
        "mask + backproject": t3 - t2,
        "voxel down-sample": t4 - t3,
        "floor (RANSAC)": t5 - t4,
        "DBSCAN": t6 - t5,
        "pick + sphere fit": t7 - t6,
        "points": len(cloud),
        "after voxel": len(small),
    }


def costs(frames):
    print("median ms per frame (distractor scenario, seeds 0..; colour render included)")
    for width, height in ((320, 240), (640, 480)):
        for voxel in (0.01, 0.02):
            samples = []
            for seed in range(frames):
                with sim.World(seed=seed, scenario="distractor", width=width, height=height) as w:
                    w.render()  # the first render creates the GL context: not a frame's cost
                    w.render_depth()
                    samples.append(_stages(w, voxel))
            keys = [k for k in samples[0] if k not in ("points", "after voxel")]
            median = {k: 1000 * statistics.median(s[k] for s in samples) for k in keys}
            total = 1000 * statistics.median(sum(s[k] for k in keys) for s in samples)
            n = statistics.median(s["points"] for s in samples)
            m = statistics.median(s["after voxel"] for s in samples)
            print(
                f"  {width}x{height}, voxel {100 * voxel:.0f} cm ({n:.0f} points -> {m:.0f}): "
                + ", ".join(f"{k} {v:.1f}" for k, v in median.items())
            )
            verdict = "fits" if total < FRAME_MS else "does not fit"
            print(f"    whole pipeline {total:.1f} ms: {verdict} a 30 Hz frame ({FRAME_MS:.1f} ms)")


def _camera_truth(w):
    cid = w.model.camera("q1_camera").id
    rel = w.data.cam_xmat[cid].reshape(3, 3).T @ (w.ball_position() - w.data.cam_xpos[cid])
    return rel * np.array([1.0, -1.0, -1.0])


def accuracy(repeats):
    print("ball centre error against MuJoCo (320x240, voxel 2 cm): median / max mm, misses")
    distances = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5)
    with sim.World(seed=0, width=320, height=240) as w:
        for noise in (0.0, 0.005, 0.01, 0.02):
            line = []
            for d in distances:
                errors, misses = [], 0
                for k in range(repeats):
                    bearing = math.radians(-20 + 40 * k / max(repeats - 1, 1))
                    w.place_robot(0.0, 0.0, 0.0)
                    w.place_ball(d * math.cos(bearing), d * math.sin(bearing))
                    depth = w.render_depth(noise=noise, seed=k)
                    ball = points.find_ball_3d(w.render(), depth, w.intrinsics)
                    if ball is None:
                        misses += 1
                    else:
                        errors.append(1000 * np.linalg.norm(ball.camera_xyz - _camera_truth(w)))
                shown = f"{np.median(errors):.0f}/{max(errors):.0f}" if errors else "-"
                line.append(f"{d} m {shown}" + (f" ({misses} missed)" if misses else ""))
            print(f"  noise {noise} m at 1 m: " + ", ".join(line))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames")
    args = parser.parse_args()
    costs(5 if args.quick else 15)
    accuracy(3 if args.quick else 9)


if __name__ == "__main__":
    main()
