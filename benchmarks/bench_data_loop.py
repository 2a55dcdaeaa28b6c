"""The data loop at a scale a notebook cannot afford: does the failure rate fall round by round?

Starts, as lesson 5 does, from a "lab" model trained on 24 frames in the article's light only
(seed 11), then runs ``learned.data_loop``: per round, the failure rate in fixed measuring worlds
(the same every round, never trained on), then closed-loop episodes in fresh randomised worlds
whose wrong frames (against the simulator's ground truth, at most 4 an episode) join the training
set, retrained. Prints every round's failure rate and training set size; ``--store`` also writes
them to ``notebooks/data/05_data_loop.json``, which lesson 5 shows as stored results. Nothing is
asserted.

Run: ``.venv/bin/python benchmarks/bench_data_loop.py [--store]`` (``--quick``: fewer episodes).
"""

import argparse
import json
import time
from pathlib import Path

from q1course import data, learned

OUT = Path(__file__).resolve().parent.parent / "notebooks" / "data" / "05_data_loop.json"
SETUP = {"episodes": 16, "rounds": 4, "duration": 2.0, "camera_hz": 10.0, "per_episode": 4}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--store", action="store_true", help=f"write the rounds to {OUT.name}")
    args = parser.parse_args(argv)
    setup = dict(SETUP, episodes=4, rounds=2) if args.quick else dict(SETUP)
    start = time.perf_counter()
    lab = list(data.frames(24, seed=11, factors=(), splits="train"))
    _, history = learned.data_loop(lab, seed=0, **setup)
    elapsed = time.perf_counter() - start
    print(
        f"{setup['episodes']} episodes of {setup['duration']:.0f} s at {setup['camera_hz']:.0f} Hz "
        f"to measure (the same worlds every round), {setup['episodes']} in fresh worlds to learn "
        f"from; up to {setup['per_episode']} failure frames an episode added per round"
    )
    for r in history:
        print(
            f"  round {r.round}: {r.failures:4d} of {r.frames} frames wrong "
            f"({100 * r.failure_rate:5.1f} %), trained on {r.training_frames} frames"
        )
    print(f"total {elapsed:.0f} s")
    if args.store:
        rows = [
            {
                "round": r.round,
                "frames": r.frames,
                "failures": r.failures,
                "training_frames": r.training_frames,
            }
            for r in history
        ]
        OUT.write_text(json.dumps({"setup": setup, "rounds": rows}, indent=1) + "\n")
        print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
