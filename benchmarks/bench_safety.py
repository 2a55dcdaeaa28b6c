"""What lesson 8's engineering costs: the safety layer per frame, loading the parameters file,
and the loop with and without the layer.

Prints, from one run (figures are compared within the run, never asserted):

1. ``SafetyLayer.step`` per call (microseconds), against the 33 ms between frames at 30 Hz;
2. ``params.load`` of the shipped file (milliseconds; done once, at start);
3. ``loop.follow`` at 320x240 with and without the layer: wall seconds (fastest of the
   repetitions, since machine load only ever adds time) and the ratio.

Run: ``.venv/bin/python benchmarks/bench_safety.py`` (``--quick`` for one short repetition).
"""

import argparse
import time

import numpy as np

from q1course import loop, params, sim
from q1course.controller import Twist
from q1course.safety import SafetyLayer


def _step_cost(calls):
    rng = np.random.default_rng(0)
    commands = [None if rng.random() < 0.2 else Twist(*rng.normal(0, 1, 2)) for _ in range(calls)]
    layer = SafetyLayer()
    start = time.perf_counter()
    for k, command in enumerate(commands):
        layer.step(command, k / 30)
    return (time.perf_counter() - start) / calls


def _load_cost(repeats):
    start = time.perf_counter()
    for _ in range(repeats):
        params.load()
    return (time.perf_counter() - start) / repeats


def _episode_seconds(safety, duration):
    small = params.load().replace(
        "simple_controller", kp=0.02, image_width=320, image_center_x=160.0, center_tolerance=15.0
    )
    with sim.World(seed=3, width=320, height=240) as world:
        world.render()
        start = time.perf_counter()
        loop.follow(
            world,
            controller=small.controller(),
            duration=duration,
            safety=small.safety() if safety else None,
        )
        return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one short repetition")
    args = parser.parse_args()
    repeats, duration = (1, 2.0) if args.quick else (3, 6.0)
    step = _step_cost(20_000)
    print(
        f"SafetyLayer.step: {1e6 * step:.1f} µs per call "
        f"({100 * step / (1 / 30):.3f} % of a 30 Hz frame)"
    )
    print(f"params.load (shipped file): {1e3 * _load_cost(20):.2f} ms")
    times = {True: [], False: []}
    for _ in range(repeats):  # alternate, so load on the machine hits both alike
        for safety in (False, True):
            times[safety].append(_episode_seconds(safety, duration))
    bare, safe = min(times[False]), min(times[True])
    print(
        f"follow {duration:g} s at 320x240: {bare:.2f} s without the layer, {safe:.2f} s with it "
        f"(ratio {safe / bare:.3f})"
    )


if __name__ == "__main__":
    main()
