"""``q1course grade``: find the submissions, grade them in parallel, write gradebook and feedback.

SUBMISSIONS holds one entry per student: a folder (its notebooks are matched to exercises by
their ``q1course.exercise`` metadata or their file name ``NN_...``) or a single notebook file
(the student is the file's stem). Each notebook is graded by :mod:`.worker` in its own process
group, killed if it overruns, so one bad notebook costs its own tasks and the batch goes on.

The gradebook is rewritten atomically (temporary file, then ``os.replace``) after each
student, and a re-run keeps the grades it already holds and grades only the (student, exercise)
pairs it has none for, so a crash loses nothing written and a later exercise adds its columns.
"""

import argparse
import csv
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from .tasks import LESSONS, case_file, tasks_of


def lesson_of(path):
    """Which exercise a submitted notebook is: its metadata, else its file name; None if neither."""
    try:
        with open(path, encoding="utf-8") as handle:
            exercise = json.load(handle).get("metadata", {}).get("q1course", {}).get("exercise")
        if exercise in LESSONS:
            return exercise
    except (OSError, ValueError, AttributeError):
        pass
    match = re.search(r"(?:^|[^0-9])(0[1-4])_", path.name)
    if match:
        return next(name for name in LESSONS if name.startswith(match.group(1) + "_"))
    return None


def discover(root):
    """``{student: {lesson: notebook path}}`` and a list of notebooks nobody could place."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"SUBMISSIONS must be a folder with one folder or notebook per student, got {root}")
    students, unplaced = {}, []
    for entry in sorted(root.iterdir()):
        if entry.name.startswith("."):
            continue
        if entry.is_dir():
            notebooks = sorted(p for p in entry.rglob("*.ipynb") if ".ipynb_checkpoints" not in p.parts)
            student = entry.name
        elif entry.suffix == ".ipynb":
            notebooks, student = [entry], entry.stem
        else:
            continue
        found = students.setdefault(student, {})
        for notebook in notebooks:
            lesson = lesson_of(notebook)
            if lesson is None or lesson in found:
                unplaced.append(notebook)
            else:
                found[lesson] = notebook
    return students, unplaced


def _kill_group(pgid):
    """SIGKILL process group ``pgid``; a group that is already gone is no error."""
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _run_worker(notebook, lesson, limits):
    """Grade one notebook in a child process group; never raises."""
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="q1grade-result-") as scratch:
        result_path = Path(scratch) / "result.json"
        command = [sys.executable, "-m", "q1course.grading.worker", str(notebook), lesson, str(result_path),
                   "--timeout", str(limits["timeout"]), "--cell-timeout", str(limits["cell_timeout"]),
                   "--call-timeout", str(limits["call_timeout"])]
        if limits.get("cases"):
            command += ["--cases", str(limits["cases"])]
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                   start_new_session=True)
        try:
            _, stderr = process.communicate(timeout=limits["timeout"] + 60)
            if process.returncode != 0:
                last = stderr.decode("utf-8", "replace").strip().splitlines()[-1:] or [""]
                failure = f"the grader's worker failed (exit {process.returncode}): {last[0][:200]}"
            else:
                failure = None
        except subprocess.TimeoutExpired:
            _kill_group(process.pid)
            process.communicate()
            failure = f"the notebook ran past its time limit of {limits['timeout']:g} s"
        # Anything the worker left behind in its own process group. Not the kernel: jupyter_client
        # starts it in a session of its own; the worker shuts it down, and a kernel whose worker
        # was killed exits by itself (ipykernel polls for its parent, JPY_PARENT_PID).
        _kill_group(process.pid)
        if failure is None:
            try:
                return json.loads(result_path.read_text())
            except (OSError, ValueError):
                failure = "the grader's worker wrote no result"
    reason = f"not graded: {failure}"
    tasks = {t.id: {"points": 0, "max": t.points, "reason": reason} for t in tasks_of(lesson)}
    return {"tasks": tasks, "notes": [failure], "seconds": time.monotonic() - started}


def columns(lessons):
    """Gradebook task columns of ``lessons``, in course order."""
    return [task.id for lesson in sorted(lessons) for task in tasks_of(lesson)]


def read_gradebook(path):
    """Rows already written, ``{student: row dict}``, and their task columns (empty if no file)."""
    path = Path(path)
    if not path.exists():
        return {}, []
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        rows = {row["student"]: row for row in reader}
        return rows, [name for name in (reader.fieldnames or []) if name not in ("student", "total")]


def write_gradebook(path, rows, task_columns):
    """Write ``rows`` atomically: a reader sees the old file or the new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(prefix=path.name, suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(descriptor, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, ["student", *task_columns, "total"], extrasaction="ignore")
            writer.writeheader()
            for student in sorted(rows):
                writer.writerow(rows[student])
            handle.flush()
            os.fsync(handle.fileno())
        # mkstemp makes the file private (0600); a gradebook keeps its mode, a new one is 0644.
        os.chmod(temporary, path.stat().st_mode & 0o777 if path.exists() else 0o644)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def _points(value):
    return f"{value:g}"


def student_row(student, results, lessons, kept=None, kept_feedback=""):
    """A gradebook row and a feedback text from the workers' results for one student.

    A task of a lesson not submitted gets an empty cell (it counts 0 in the total), so a later
    run grades it once it is submitted. ``kept`` is the student's row from an earlier run: its
    cells of other lessons stay, ``kept_feedback`` (that run's text) keeps their sections, and
    the total is summed again over the whole row.
    """
    row, lines = {"student": student}, []
    kept_lessons = set()
    if kept:
        kept_lessons = {lesson for lesson in LESSONS if lesson not in lessons
                        and any(kept.get(task.id) not in (None, "") for task in tasks_of(lesson))}
        row.update({task.id: kept[task.id] for lesson in kept_lessons for task in tasks_of(lesson)
                    if task.id in kept})
        lines += [line for section, line in _sections(kept_feedback) if section in kept_lessons]
    for lesson in sorted(lessons):
        result = results.get(lesson)
        lines.append(f"== {lesson} ==")
        for task in tasks_of(lesson):
            graded = result["tasks"][task.id] if result else {"points": 0, "reason": "not submitted"}
            row[task.id] = _points(graded["points"]) if result else ""
            reason = graded["reason"] or "all cases right"
            lines.append(f"{task.id:<28} {_points(graded['points']):>5} / {task.points:<3} {reason}")
        for note in (result or {}).get("notes", []):
            lines.append(f"  note: {note}")
    total = sum(float(row[task.id]) for lesson in LESSONS for task in tasks_of(lesson) if row.get(task.id))
    possible = sum(task.points for lesson in set(lessons) | kept_lessons for task in tasks_of(lesson))
    row["total"] = _points(round(total, 2))
    lines.append(f"TOTAL {_points(round(total, 2))} / {possible}")
    return row, "\n".join(lines) + "\n"


def _sections(feedback):
    """``(lesson, line)`` for each line of a feedback text under its ``== lesson ==`` header."""
    lesson = None
    for line in feedback.splitlines():
        if line.startswith("== ") and line.endswith(" =="):
            lesson = line[3:-3]
        elif line.startswith("TOTAL "):
            continue
        if lesson is not None:
            yield lesson, line


def graded_lessons(row):
    """Lessons whose every task has a grade in a gradebook ``row`` (empty cells: not graded yet)."""
    return {lesson for lesson in LESSONS if all(row.get(task.id) not in (None, "") for task in tasks_of(lesson))}


def _parser():
    parser = argparse.ArgumentParser(prog="q1course grade", description="Grade exercise notebooks.")
    parser.add_argument("submissions", help="folder with one folder or notebook per student")
    parser.add_argument("--out", default="gradebook.csv", help="gradebook CSV (default: gradebook.csv)")
    parser.add_argument("--feedback", default=None,
                        help="folder for one feedback file per student (default: <out stem>_feedback)")
    parser.add_argument("--jobs", type=int, default=1, help="notebooks graded at once (default: 1)")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per notebook (default: 300)")
    parser.add_argument("--cell-timeout", type=float, default=60.0, help="seconds per notebook cell (default: 60)")
    parser.add_argument("--call-timeout", type=float, default=10.0, help="seconds per graded call (default: 10)")
    parser.add_argument("--lessons", default=None,
                        help="comma-separated exercises to grade, e.g. 01,02 (default: those submitted)")
    parser.add_argument("--regrade", action="store_true", help="grade again students already in the gradebook")
    parser.add_argument("--cases", default=None, metavar="DIR",
                        help="folder of your own hidden cases NN_*.json (default: the shipped, public ones)")
    return parser


def _choose_lessons(option, students):
    if option is None:
        return sorted({lesson for found in students.values() for lesson in found}) or sorted(LESSONS)
    chosen = []
    for item in option.split(","):
        matches = [name for name in LESSONS if name == item.strip() or name.startswith(item.strip() + "_")]
        if not matches:
            raise ValueError(f"--lessons: unknown exercise {item!r}; known: {', '.join(LESSONS)}")
        chosen += matches
    return sorted(set(chosen))


def main(argv=None):
    """``q1course grade SUBMISSIONS --out gradebook.csv [--jobs N] [--timeout S] ...``; exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    for name in ("timeout", "cell_timeout", "call_timeout"):
        if not getattr(args, name) > 0:
            parser.error(f"--{name.replace('_', '-')} must be a positive number of seconds, got {getattr(args, name)}")
    try:
        students, unplaced = discover(args.submissions)
        lessons = _choose_lessons(args.lessons, students)
    except ValueError as error:
        parser.error(str(error))
    cases = None
    if args.cases is not None:
        cases = Path(args.cases).resolve()
        missing = [case_file(lesson, cases).name for lesson in lessons if not case_file(lesson, cases).is_file()]
        if missing:
            parser.error(f"--cases: {cases} must hold the case file of each exercise graded; missing {', '.join(missing)}")
    out = Path(args.out)
    feedback_dir = Path(args.feedback) if args.feedback else out.with_name(out.stem + "_feedback")
    feedback_dir.mkdir(parents=True, exist_ok=True)
    rows, old_columns = ({}, []) if args.regrade else read_gradebook(out)
    known = columns(LESSONS)
    task_columns = [c for c in known if c in set(columns(lessons)) | set(old_columns)]
    # Resume per student and lesson: what an earlier run graded stays, the rest is graded now.
    todo, wanted = {}, {}  # student -> {lesson: notebook} to grade now; -> lessons their row gets now
    for s, found in students.items():
        missing = [lesson for lesson in lessons if lesson not in graded_lessons(rows.get(s, {}))
                   and (lesson in found or s not in rows)]
        if missing:
            todo[s] = {lesson: found[lesson] for lesson in missing if lesson in found}
            wanted[s] = missing
    for path in unplaced:
        print(f"q1course grade: skipped {path}: not an exercise notebook 01-04 (or a second copy)", file=sys.stderr)
    limits = {"timeout": args.timeout, "cell_timeout": args.cell_timeout, "call_timeout": args.call_timeout,
              "cases": cases}
    jobs = [(s, lesson, path) for s, found in todo.items() for lesson, path in found.items()]
    kept = {s: rows.get(s) for s in todo}
    results = {s: {} for s in todo}
    lock = threading.Lock()
    started = time.monotonic()

    def finish(student):
        feedback = feedback_dir / f"{student}.txt"
        old = feedback.read_text(encoding="utf-8") if kept[student] and feedback.exists() else ""
        row, text = student_row(student, results[student], wanted[student], kept[student], old)
        feedback.write_text(text, encoding="utf-8")
        rows[student] = row
        write_gradebook(out, rows, task_columns)

    from tqdm import tqdm

    for student, found in todo.items():  # students with nothing to grade still get a row
        if not found:
            finish(student)
    pending = {s: sum(1 for j in jobs if j[0] == s) for s in todo}
    with ThreadPoolExecutor(max_workers=args.jobs) as pool, \
            tqdm(total=len(jobs), unit="nb", desc="grading", file=sys.stderr, disable=None) as bar:
        futures = {pool.submit(_run_worker, path, lesson, limits): (s, lesson) for s, lesson, path in jobs}
        for future in as_completed(futures):
            student, lesson = futures[future]
            with lock:
                results[student][lesson] = future.result()
                pending[student] -= 1
                if pending[student] == 0:
                    finish(student)
            bar.update(1)
    seconds = time.monotonic() - started
    print(f"graded {len(jobs)} notebooks of {len(todo)} students in {seconds:.1f} s "
          f"(grades already in {out} kept); gradebook: {out}, feedback: {feedback_dir}/")
    return 0
