"""The data loop at a scale a notebook cannot afford: does the failure rate fall round by round?

Starts from the small model lesson 5 trains (24 randomised frames, seed 11), then runs
``learned.data_loop``: per round, the failure rate in fixed measuring worlds, then closed-loop
episodes in fresh randomised worlds whose frames the detector got wrong (against the simulator's
ground truth) join the training set, retrained. Prints the failure rate of every round and the
training set's size. Nothing is asserted.

Run: ``.venv/bin/python benchmarks/bench_data_loop.py`` (``--quick``: fewer episodes).
"""

import argparse
import time

from q1course import data, learned


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    episodes, rounds = (3, 2) if args.quick else (6, 3)
    start = time.perf_counter()
    frames = list(data.frames(24, seed=11, splits="train"))
    _, history = learned.data_loop(
        frames, rounds=rounds, episodes=episodes, seed=0, duration=8.0, camera_hz=10.0, max_added=60
    )
    print(
        f"{episodes} episodes of 8 s at 10 Hz to measure (the same worlds every round), "
        f"{episodes} in fresh worlds to learn from; up to 60 failure frames added per round"
    )
    for r in history:
        print(
            f"  round {r.round}: {r.failures:4d} of {r.frames} frames wrong "
            f"({100 * r.failure_rate:5.1f} %), trained on {r.training_frames} frames"
        )
    print(f"total {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
