"""Lesson 7's stored table: stopping 0.25 m from the ball by blob area (lesson 4) or 3-D position.

Runs :func:`q1course.depth_loop.compare_stops` over seeded starts of the static, moving and
distractor scenarios (exact depth, then depth noise of 1 cm at 1 m, then the static starts in dimmer
light) and writes the rows to ``notebooks/data/07_stop_comparison.json``, which the lesson loads
(a 3-D frame costs 20-30 ms here: 35 episodes of 15 s take several minutes, too long for a lesson).

    .venv/bin/python benchmarks/stop_comparison.py          # regenerate the lesson's data
"""

import json
import time
from pathlib import Path

from q1course import depth_loop

OUT = Path(__file__).resolve().parent.parent / "notebooks" / "data" / "07_stop_comparison.json"
SETTINGS = {
    "seeds": list(range(5)),
    "stop_distance": 0.25,
    "width": 320,
    "height": 240,
    "duration": 15.0,
    "camera_hz": 30.0,
}
RUNS = [
    {"scenarios": ["static", "moving", "distractor"], "noise": 0.0, "lighting": 1.0},
    {"scenarios": ["static", "moving", "distractor"], "noise": 0.01, "lighting": 1.0},
    {"scenarios": ["static"], "noise": 0.0, "lighting": 0.8},
]


def main():
    started = time.perf_counter()
    rows = []
    for run in RUNS:
        rows += depth_loop.compare_stops(
            scenarios=run["scenarios"],
            seeds=SETTINGS["seeds"],
            stop_distance=SETTINGS["stop_distance"],
            width=SETTINGS["width"],
            height=SETTINGS["height"],
            duration=SETTINGS["duration"],
            camera_hz=SETTINGS["camera_hz"],
            noise=run["noise"],
            lighting=run["lighting"],
        )
        print(f"{run}: done after {time.perf_counter() - started:.0f} s", flush=True)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    about = (
        "Final robot-ball distance after stopping by blob area (lesson 4) or by the 3-D "
        "position (lesson 7); written by benchmarks/stop_comparison.py"
    )
    OUT.write_text(
        json.dumps({"about": about, "settings": SETTINGS, "runs": RUNS, "rows": rows}, indent=1)
        + "\n"
    )
    print(f"wrote {len(rows)} rows to {OUT} in {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
