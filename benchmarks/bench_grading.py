"""How long does grading take, sandbox included?

Prints, from one run (figures are compared within a run, never asserted):

1. The sandbox's own start-up: ``python -c pass`` plain and inside bubblewrap, and a kernel
   (``Session.start`` on an empty notebook) without and with the sandbox (median seconds).
2. Lesson 04's per-frame controller calls: one notebook cell per call (how the grader called the
   controller before) against the socket stream it uses now, in milliseconds per call.
3. Each solution notebook graded by a worker process exactly as ``q1course grade --jobs 1`` runs it
   (sandboxed, student edition built once beforehand, as the batch does), in seconds, and their sum:
   the cost of one fully solved submission of every exercise (target: <= 12 s on an idle machine).

Run: ``.venv/bin/python benchmarks/bench_grading.py`` (``--quick``: one repetition; ``--lessons
01,04``: section 3 for those only; ``--baseline DIR``: also time the grader of an older checkout at
DIR on each notebook, right after, for a before/after under the same load). Load from other
processes inflates every figure; ``os.getloadavg()`` is printed with them.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import nbformat

from q1course import ASSETS
from q1course.grading import batch, edition, sandbox
from q1course.grading.kernel import Session
from q1course.grading.tasks import LESSONS
from q1course.vision import Target

ROOT = Path(__file__).resolve().parent.parent


def _median_seconds(function, repeats):
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def _sandboxed(folder, command):
    work, sockets = folder / "work", folder / "sockets"
    work.mkdir(exist_ok=True)
    sockets.mkdir(exist_ok=True)
    sandbox.hand_over(work, sockets)
    return sandbox.command(
        command,
        work=work,
        sockets=sockets,
        edition=folder / "edition" / "q1course",
        package_dir=edition.package_dir(),
    )


def startup(folder, repeats):
    print("1. start-up (median of", repeats, "runs)")
    plain = _median_seconds(
        lambda: subprocess.run([sys.executable, "-c", "pass"], check=True), repeats
    )
    jailed_command = _sandboxed(folder, [sys.executable, "-c", "pass"])
    jailed = _median_seconds(lambda: subprocess.run(jailed_command, check=True), repeats)
    print(
        f"   python -c pass         plain {plain:6.3f} s   in the sandbox {jailed:6.3f} s   "
        f"(+{jailed - plain:.3f} s)"
    )
    empty = nbformat.v4.new_notebook()

    def kernel(jail):
        work = tempfile.mkdtemp(dir=folder)
        session = Session(empty, work, 30, 10, time.monotonic() + 60, jail)
        session.start()
        session.dispose()

    jail = {"edition": str(folder / "edition" / "q1course"), "limits": sandbox.Limits()}
    bare = _median_seconds(lambda: kernel(None), repeats)
    boxed = _median_seconds(lambda: kernel(jail), repeats)
    print(
        f"   kernel start           plain {bare:6.3f} s   in the sandbox {boxed:6.3f} s   "
        f"(+{boxed - bare:.3f} s)"
    )


def frame_calls(folder, calls):
    print(f"2. lesson 04's per-frame controller calls ({calls} calls, sandboxed kernel)")
    notebook = nbformat.v4.new_notebook()
    notebook.cells = [
        nbformat.v4.new_code_cell(
            "from q1course.controller import Twist\n\nclass StopAtBall:\n"
            "    def __call__(self, target):\n        if target is None:\n"
            "            return Twist(0.0, 0.0)\n"
            "        return Twist(0.05, 0.002 * (160 - target.x))"
        )
    ]
    jail = {"edition": str(folder / "edition04" / "q1course"), "limits": sandbox.Limits()}
    session = Session(notebook, tempfile.mkdtemp(dir=folder), 30, 10, time.monotonic() + 300, jail)
    session.start()
    session.call("StopAtBall", (), instantiate=True)
    target = (Target(100.0, 120.0, 500.0),)
    started = time.perf_counter()
    for _ in range(calls):
        session.call("__q1grade_instance__", target)
    one_by_one = (time.perf_counter() - started) / calls
    started = time.perf_counter()
    with session.stream("__q1grade_instance__") as call:
        for _ in range(calls):
            call(target)
    streamed = (time.perf_counter() - started) / calls
    session.dispose()
    print(
        f"   a notebook cell per call {1000 * one_by_one:7.2f} ms   "
        f"the stream {1000 * streamed:7.3f} ms   (x{one_by_one / streamed:.0f}; "
        f"{_EXERCISE_04_CALLS} calls: {_EXERCISE_04_CALLS * one_by_one:.1f} s -> "
        f"{_EXERCISE_04_CALLS * streamed:.2f} s)"
    )


def _calls_per_submission():
    """Controller calls grading one exercise 04 makes: camera frames over its hidden starts."""
    spec = json.loads((ASSETS.parent / "grading" / "cases" / "04_closed_loop_sim.json").read_text())
    episodes = spec["episodes"]
    seconds = [episodes["durations"].get(s, episodes["duration"]) for s, _ in episodes["starts"]]
    return round(sum(seconds) * episodes["camera_hz"])


_EXERCISE_04_CALLS = _calls_per_submission()


def _baseline_worker(baseline, notebook, lesson, folder):
    """Seconds an older grader's worker (its package at ``baseline``) takes on ``notebook``."""
    env = {**os.environ, "PYTHONPATH": str(baseline)}
    started = time.perf_counter()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "q1course.grading.worker",
            str(notebook),
            lesson,
            str(folder / "baseline.json"),
        ],
        env=env,
        cwd=baseline,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - started


def solutions(folder, lessons, baseline=None):
    print("3. each solution notebook, graded by a worker as `q1course grade --jobs 1` does")
    started = time.perf_counter()
    editions = batch._editions(lessons, folder / "editions")
    built = time.perf_counter() - started
    print(f"   student editions built for {len(lessons)} exercises in {built:.2f} s")
    total = before = 0.0
    for lesson in lessons:
        notebook = ROOT / "solutions" / f"{lesson}.ipynb"
        limits = {
            "timeout": 300,
            "cell_timeout": 60,
            "call_timeout": 10,
            "edition": editions[lesson],
        }
        started = time.perf_counter()
        result = batch._run_worker(notebook, lesson, limits)
        seconds = time.perf_counter() - started
        total += seconds
        earned = sum(t["points"] for t in result.get("tasks", {}).values())
        possible = sum(t["max"] for t in result.get("tasks", {}).values())
        old = ""
        if baseline is not None:  # right after, under the same load
            old_seconds = _baseline_worker(baseline, notebook, lesson, folder)
            before += old_seconds
            old = f"; baseline grader {old_seconds:6.2f} s"
        print(f"   {lesson:<24} {seconds:6.2f} s ({earned:g} / {possible} points{old})")
    line = f"   one fully solved submission: {total:.1f} s with --jobs 1 (target <= 12 s)"
    print(line + (f"; baseline {before:.1f} s" if baseline is not None else ""))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument(
        "--lessons", default=None, help="exercises for section 3, e.g. 01,04 (default: all)"
    )
    parser.add_argument(
        "--baseline",
        default=None,
        metavar="DIR",
        help="an older checkout of the course (e.g. `git worktree add DIR main`): its grader "
        "is timed on each solution right after this one",
    )
    args = parser.parse_args(argv)
    sandbox.check()
    lessons = sorted(LESSONS) if args.lessons is None else batch._choose_lessons(args.lessons, {})
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="q1grade-bench-") as scratch:
        folder = Path(scratch)
        edition.build("01_hsv_segmentation", folder / "edition" / "q1course")
        edition.build("04_closed_loop_sim", folder / "edition04" / "q1course")
        startup(folder, 1 if args.quick else 5)
        frame_calls(folder, 50 if args.quick else 300)
        solutions(folder, lessons, Path(args.baseline).resolve() if args.baseline else None)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
