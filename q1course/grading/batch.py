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
import stat
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from .tasks import LESSONS, case_file, tasks_of

MAX_NOTEBOOK_BYTES = 20 << 20
"""A submitted notebook larger than this is not read (nor graded)."""
STUDENT_NAME = re.compile(r"[^\W_][\w.-]{0,63}")
"""A student's name (folder, or notebook stem): a letter or digit first, then at most 63 letters,
digits, ``_ . -``. Nothing else reaches a file name or the gradebook (no path separators, no
formula prefixes ``= + - @``, no control characters, no name too long for the file system)."""


class NotAFile(ValueError):
    """A submitted path that is not a regular file of the submissions folder (said in ``str``)."""


def read_submitted(path, limit=MAX_NOTEBOOK_BYTES):
    """The bytes of the regular file at ``path``, never through a symbolic link.

    Raises :class:`NotAFile` (a message that names no content) for a link, a FIFO, a device, a
    folder or a file over ``limit`` bytes. The batch and the worker run outside the sandbox, as
    the instructor: what a student submits must never make them open something else.
    """
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as error:
        raise NotAFile(f"cannot be opened as a regular file ({error.strerror})") from None
    with os.fdopen(descriptor, "rb") as handle:
        info = os.fstat(handle.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise NotAFile("is not a regular file")
        if info.st_size > limit:
            raise NotAFile(f"is larger than {limit >> 20} MB")
        data = handle.read(limit + 1)
    if len(data) > limit:
        raise NotAFile(f"is larger than {limit >> 20} MB")
    return data


def lesson_of(path):
    """Which exercise a submitted notebook is: its metadata, else its file name; None if neither."""
    try:
        exercise = (
            json.loads(read_submitted(path)).get("metadata", {}).get("q1course", {}).get("exercise")
        )
        if exercise in LESSONS:
            return exercise
    except (ValueError, AttributeError, RecursionError):  # not JSON, not a dict, nested too deep
        pass
    for match in re.finditer(r"(?:^|[^0-9])([0-9]{2})_", path.name):
        found = [name for name in LESSONS if name.startswith(match.group(1) + "_")]
        if found:
            return found[0]
    return None


MAX_DEPTH = 16
"""Folders nested deeper than this inside a submission are not looked into."""


def walk_submitted(folder):
    """``(parent, names)`` for every real folder under ``folder``, parents first, names sorted.

    Iterative and never following a link to a folder (``names`` lists links, files, FIFOs and
    devices alike: the caller checks each with ``os.lstat``); ``.ipynb_checkpoints`` and folders
    more than :data:`MAX_DEPTH` deep are skipped, so no nesting a student builds can exhaust it.
    """
    pending = [(Path(folder), 0)]
    while pending:
        parent, depth = pending.pop()
        try:
            entries = sorted(os.scandir(parent), key=lambda entry: entry.name)
        except OSError:
            continue  # unreadable, or gone since it was listed
        names = []
        for entry in entries:
            if entry.is_dir(follow_symlinks=False):
                if entry.name != ".ipynb_checkpoints" and depth < MAX_DEPTH:
                    pending.append((Path(entry.path), depth + 1))
            else:
                names.append(entry.name)
        yield parent, names


def _notebooks_in(folder, refused):
    """The regular ``*.ipynb`` files under the real folder ``folder``, never following a link.

    Links, FIFOs and devices named ``*.ipynb`` go to ``refused`` as ``(path, why)``.
    """
    found = []
    for parent, names in walk_submitted(folder):
        for name in names:
            path = parent / name
            if not name.endswith(".ipynb"):
                continue
            mode = os.lstat(path).st_mode
            if stat.S_ISREG(mode):
                found.append(path)
            else:
                refused.append((path, "not a regular file (a link, FIFO or device)"))
    return sorted(found)


def real_folder(path):
    """True if ``path`` is a folder itself, not a symbolic link to one."""
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def _exercise_named(student):
    """True if a student's name starts with an exercise's (``01_hsv_segmentation``, ...)."""
    return any(student.startswith(name) for name in LESSONS)


def discover(root, refused=None):
    """``{student: {lesson: notebook path}}`` and a list of notebooks nobody could place.

    Only real folders and regular notebook files directly in ``root`` are students; a symbolic
    link, FIFO or device (anywhere under ``root``) and a name :data:`STUDENT_NAME` refuses are
    skipped and listed in ``refused`` as ``(path, why)``. Two entries of the same student
    (``ann.ipynb`` and ``ann/``) raise ValueError naming both: merging them would let either
    overwrite the other's grade. So does an entry named like an exercise (one student's
    notebooks put directly in ``root``, or a folder per exercise): it would grade each notebook
    as a student, and the rows it wrote would stay in the gradebook for every later run.
    """
    refused = [] if refused is None else refused
    root = Path(root)
    if not root.is_dir():
        raise ValueError(
            f"SUBMISSIONS must be a folder with one folder or notebook per student, got {root}"
        )
    root = root.resolve()  # the instructor's own path may be a link; nothing inside it may
    entries = {}
    for entry in sorted(root.iterdir()):
        if entry.name.startswith("."):
            continue
        mode = os.lstat(entry).st_mode
        if stat.S_ISDIR(mode):
            student = entry.name
        elif stat.S_ISREG(mode) and entry.suffix == ".ipynb":
            student = entry.stem
        elif stat.S_ISREG(mode):
            continue  # a stray file of the instructor's (a CSV, a README)
        else:
            refused.append((entry, "not a regular file or folder (a link, FIFO or device)"))
            continue
        if not STUDENT_NAME.fullmatch(student):
            refused.append((entry, "not a student name (letters, digits, _ . -, 64 at most)"))
            continue
        entries.setdefault(student, []).append(entry)
    misplaced = sorted(e.name for s, found in entries.items() if _exercise_named(s) for e in found)
    if misplaced:
        raise ValueError(
            f"{root} holds entries named like exercises ({', '.join(misplaced)}), but it must "
            "hold one entry per student: put a student's notebooks in a folder named for the "
            "student (SUBMISSIONS/alice/01_hsv_segmentation.ipynb, ...) or submit one notebook "
            "named for the student (SUBMISSIONS/alice.ipynb); see INSTRUCTORS.md, section 2"
        )
    twice = {s: found for s, found in entries.items() if len(found) > 1}
    if twice:
        listed = "; ".join(" and ".join(str(p) for p in found) for found in twice.values())
        raise ValueError(f"two submissions of the same student, grade neither: {listed}")
    students, unplaced = {}, []
    for student, (entry,) in entries.items():
        notebooks = _notebooks_in(entry, refused) if entry.is_dir() else [entry]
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


_RUNNING = set()
"""Process group ids of the workers running now (each worker's sandbox dies with its worker)."""
_RUNNING_LOCK = threading.Lock()
_STOPPING = threading.Event()
"""Set on Ctrl-C or SIGTERM: no worker starts any more."""
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]+")
MAX_REASON_CHARS = 400


def one_line(text, limit=MAX_REASON_CHARS):
    """``text`` as one printable line: control characters and line breaks become spaces, cut at
    ``limit`` characters."""
    line = _CONTROL.sub(" ", str(text)).strip()
    return line if len(line) <= limit else line[: limit - 3] + "..."


def validated(result, lesson):
    """The worker's ``result`` checked against ``lesson``'s tasks, its reasons made one line.

    Every task of the lesson, no other, each with ``0 <= points <= max`` (a number) and the
    task's own ``max``; notes a list of strings.
    """
    tasks = {task.id: task for task in tasks_of(lesson)}
    if not isinstance(result, dict) or not isinstance(result.get("tasks"), dict):
        raise ValueError("not a result object")
    if set(result["tasks"]) != set(tasks):
        raise ValueError(f"tasks {sorted(result['tasks'])[:6]} are not the lesson's")
    clean = {}
    for task_id, graded in result["tasks"].items():
        points = graded.get("points") if isinstance(graded, dict) else None
        if (
            isinstance(points, bool)
            or not isinstance(points, (int, float))
            or not 0 <= points <= tasks[task_id].points
        ):
            raise ValueError(f"{task_id}: points {points!r} outside 0..{tasks[task_id].points}")
        if graded.get("max") != tasks[task_id].points or not isinstance(
            graded.get("reason", ""), str
        ):
            raise ValueError(f"{task_id}: wrong maximum or reason")
        clean[task_id] = {
            "points": round(float(points), 2),
            "max": tasks[task_id].points,
            "reason": one_line(graded.get("reason", "")),
        }
    notes = result.get("notes", [])
    if not isinstance(notes, list) or not all(isinstance(note, str) for note in notes):
        raise ValueError("notes are not a list of strings")
    seconds = result.get("seconds", 0.0)
    return {
        "tasks": clean,
        "notes": [one_line(note) for note in notes],
        "seconds": float(seconds) if isinstance(seconds, (int, float)) else 0.0,
    }


def _run_worker(notebook, lesson, limits):
    """Grade one notebook in a child process group; never raises.

    Returns the validated result, or ``{"failed": reason, "notes": [...]}`` when the notebook
    could not be graded (its cells stay empty and the next run tries again).
    """
    started = time.monotonic()
    # The result file is in a private folder of this process, which no sandbox ever mounts.
    with tempfile.TemporaryDirectory(prefix="q1grade-result-") as scratch:
        result_path = Path(scratch) / "result.json"
        command = [
            sys.executable,
            "-m",
            "q1course.grading.worker",
            str(notebook),
            lesson,
            str(result_path),
            "--timeout",
            str(limits["timeout"]),
            "--cell-timeout",
            str(limits["cell_timeout"]),
            "--call-timeout",
            str(limits["call_timeout"]),
        ]
        for option in ("cases", "edition", "folder"):
            if limits.get(option):
                command += [f"--{option}", str(limits[option])]
        if limits.get("no_sandbox"):
            command.append("--no-sandbox")
        with _RUNNING_LOCK:
            if _STOPPING.is_set():
                return {
                    "failed": "not graded: the batch was interrupted",
                    "notes": [],
                    "seconds": 0.0,
                }
            process = subprocess.Popen(
                command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
            )
            _RUNNING.add(process.pid)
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
        finally:
            with _RUNNING_LOCK:
                _RUNNING.discard(process.pid)
        # Anything the worker left behind in its own process group. The kernel's sandbox dies with
        # the worker (bwrap --die-with-parent), and with it everything the notebook started.
        _kill_group(process.pid)
        if not limits.get("no_sandbox"):
            from . import sandbox

            sandbox.remove_cgroups_of(process.pid)
        if failure is None:
            try:
                result = json.loads(result_path.read_text())
                if isinstance(result, dict) and isinstance(result.get("failed"), str):
                    return {"failed": one_line(result["failed"]), "notes": [], "seconds": 0.0}
                return validated(result, lesson)
            except (OSError, ValueError) as error:
                failure = f"the grader's worker wrote no valid result ({one_line(error, 150)})"
    return {
        "failed": one_line(f"not graded: {failure}"),
        "notes": [],
        "seconds": time.monotonic() - started,
    }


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
        return rows, [
            name for name in (reader.fieldnames or []) if name not in ("student", "total")
        ]


def _atomic_write(path, write, mode=0o644):
    """Call ``write(handle)`` on a temporary file beside ``path``, then rename it over ``path``.

    A reader sees the old file or the new one, never half of one. A file keeps its mode; a new
    one gets ``mode``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(prefix=path.name, suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(descriptor, "w", newline="", encoding="utf-8") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary, path.stat().st_mode & 0o777 if path.exists() else mode)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def write_gradebook(path, rows, task_columns):
    """Write ``rows`` atomically (see :func:`_atomic_write`), sorted by student."""

    def write(handle):
        writer = csv.DictWriter(handle, ["student", *task_columns, "total"], extrasaction="ignore")
        writer.writeheader()
        for student in sorted(rows):
            writer.writerow({key: _cell(value) for key, value in rows[student].items()})

    _atomic_write(path, write)


_FORMULA = ("=", "+", "-", "@", "\t", "\r")


def _cell(value):
    """``value`` safe in a spreadsheet: a text starting like a formula gets a leading ``'``.

    Names found by :func:`discover` never start so (:data:`STUDENT_NAME`); a row merged from
    another gradebook might.
    """
    return "'" + value if isinstance(value, str) and value.startswith(_FORMULA) else value


def _points(value):
    return f"{value:g}"


def _filled(row, lesson):
    return any(row.get(task.id) not in (None, "") for task in tasks_of(lesson))


def student_row(student, results, kept=None, kept_feedback=""):
    """A gradebook row and a feedback text for one student, from this run's ``results`` and before.

    ``results`` maps each lesson handled now to a worker's result, ``{"failed": reason}`` (not
    graded: empty cells) or ``{"missing": reason}`` (not submitted: empty cells, unless an
    earlier run graded it). Every other cell of ``kept`` (the student's row from an earlier run)
    and every other section of ``kept_feedback`` stays; the total is summed over the whole row.
    """
    kept = kept or {}
    row = {"student": student, **{k: v for k, v in kept.items() if k not in ("student", "total")}}
    sections = {}
    for lesson, line in _sections(kept_feedback):
        sections.setdefault(lesson, []).append(line)
    for lesson in sorted(results):
        result = results[lesson]
        if "missing" in result and _filled(kept, lesson):
            continue  # graded before, not in the folder now: the grade stays
        lines = [f"== {lesson} =="]
        problem = result.get("failed") or result.get("missing")
        for task in tasks_of(lesson):
            if problem:
                row[task.id] = ""
                lines.append(f"{task.id:<28} {'-':>5} / {task.points:<3} {problem}")
            else:
                graded = result["tasks"][task.id]
                row[task.id] = _points(graded["points"])
                reason = graded["reason"] or "all cases right"
                lines.append(
                    f"{task.id:<28} {_points(graded['points']):>5} / {task.points:<3} {reason}"
                )
        lines += [f"  note: {note}" for note in result.get("notes", [])]
        sections[lesson] = lines
    shown = [lesson for lesson in LESSONS if lesson in sections]
    total = sum(
        float(row[task.id]) for lesson in LESSONS for task in tasks_of(lesson) if row.get(task.id)
    )
    possible = sum(task.points for lesson in shown for task in tasks_of(lesson))
    row["total"] = _points(round(total, 2))
    lines = [line for lesson in shown for line in sections[lesson]]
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
        if lesson in LESSONS:
            yield lesson, line


def graded_lessons(row):
    """Lessons whose every task has a grade in a gradebook ``row`` (empty cells: not graded yet)."""
    return {
        lesson
        for lesson in LESSONS
        if all(row.get(task.id) not in (None, "") for task in tasks_of(lesson))
    }


def merge(paths, out):
    """Merge the gradebooks of shards into ``out``; ValueError if two fill a cell differently."""
    rows, conflicts = {}, []
    for path in paths:
        if not Path(path).is_file():
            raise ValueError(f"--merge: no gradebook at {path}")
        found, _ = read_gradebook(path)
        for student, row in found.items():
            merged = rows.setdefault(student, {"student": student})
            for column, value in row.items():
                if column in ("student", "total") or value in (None, ""):
                    continue
                if merged.get(column, "") not in ("", value):
                    conflicts.append(f"{student} {column}: {merged[column]} vs {value} ({path})")
                merged[column] = value
    if conflicts:
        raise ValueError(
            f"--merge: {len(conflicts)} cells differ between gradebooks, e.g. {conflicts[0]}; "
            "nothing written"
        )
    used = {column for row in rows.values() for column in row}
    task_columns = [c for c in columns(LESSONS) if c in used]
    for row in rows.values():
        row["total"] = _points(round(sum(float(row[c]) for c in task_columns if row.get(c)), 2))
    write_gradebook(out, rows, task_columns)
    return rows


def _parser():
    parser = argparse.ArgumentParser(prog="q1course grade", description="Grade exercise notebooks.")
    parser.add_argument(
        "submissions", nargs="?", help="folder with one folder or notebook per student"
    )
    parser.add_argument(
        "--out", default="gradebook.csv", help="gradebook CSV (default: gradebook.csv)"
    )
    parser.add_argument(
        "--feedback",
        default=None,
        help="folder for one feedback file per student (default: <out stem>_feedback)",
    )
    parser.add_argument("--jobs", type=int, default=1, help="notebooks graded at once (default: 1)")
    parser.add_argument(
        "--timeout", type=float, default=300.0, help="seconds per notebook (default: 300)"
    )
    parser.add_argument(
        "--cell-timeout", type=float, default=60.0, help="seconds per notebook cell (default: 60)"
    )
    parser.add_argument(
        "--call-timeout", type=float, default=10.0, help="seconds per graded call (default: 10)"
    )
    parser.add_argument(
        "--lessons",
        default=None,
        help="comma-separated exercises to grade, e.g. 01,02 (default: those submitted)",
    )
    parser.add_argument(
        "--regrade",
        action="store_true",
        help="grade again the students and exercises chosen, even those already graded",
    )
    parser.add_argument(
        "--cases",
        default=None,
        metavar="DIR",
        help="folder of your own hidden cases NN_*.json (default: the shipped, public ones)",
    )
    parser.add_argument(
        "--no-sandbox",
        action="store_true",
        help="run kernels without the bubblewrap sandbox (only for submissions you trust)",
    )
    parser.add_argument(
        "--merge",
        nargs="+",
        metavar="CSV",
        default=None,
        help="merge the gradebooks of shards into --out instead of grading",
    )
    return parser


def _choose_lessons(option, students):
    if option is None:
        return sorted({lesson for found in students.values() for lesson in found}) or sorted(
            LESSONS
        )
    chosen = []
    for item in option.split(","):
        matches = [
            name for name in LESSONS if name == item.strip() or name.startswith(item.strip() + "_")
        ]
        if not matches:
            raise ValueError(f"--lessons: unknown exercise {item!r}; known: {', '.join(LESSONS)}")
        chosen += matches
    return sorted(set(chosen))


class _Stop(BaseException):
    """SIGTERM, raised in the main thread like Ctrl-C's KeyboardInterrupt."""


def _stop(signum, frame):
    raise _Stop()


def _editions(lessons, folder):
    """A student edition of q1course per lesson, built once for the batch into ``folder``."""
    from .edition import build

    return {lesson: build(lesson, Path(folder) / lesson / "q1course") for lesson in lessons}


def main(argv=None):
    """``q1course grade SUBMISSIONS --out gradebook.csv [--jobs N] ...``; the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    out = Path(args.out)
    if args.merge:
        try:
            rows = merge(args.merge, out)
        except ValueError as error:
            print(f"q1course grade: {error}", file=sys.stderr)
            return 1
        print(f"merged {len(args.merge)} gradebooks ({len(rows)} students) into {out}")
        return 0
    if args.submissions is None:
        parser.error("SUBMISSIONS is required (or --merge A.csv B.csv ... --out ALL.csv)")
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    for name in ("timeout", "cell_timeout", "call_timeout"):
        if not getattr(args, name) > 0:
            parser.error(
                f"--{name.replace('_', '-')} must be a positive number of seconds, "
                f"got {getattr(args, name)}"
            )
    refused = []
    try:
        students, unplaced = discover(args.submissions, refused)
        lessons = _choose_lessons(args.lessons, students)
    except ValueError as error:
        parser.error(str(error))
    for path, why in refused:
        print(f"q1course grade: skipped {path}: {why}", file=sys.stderr)
    cases = None
    if args.cases is not None:
        cases = Path(args.cases).resolve()
        missing = [
            case_file(lesson, cases).name
            for lesson in lessons
            if not case_file(lesson, cases).is_file()
        ]
        if missing:
            parser.error(
                f"--cases: {cases} must hold the case file of each exercise graded; "
                f"missing {', '.join(missing)}"
            )
    for path in unplaced:
        print(
            f"q1course grade: skipped {path}: not an exercise notebook of "
            f"{', '.join(n[:2] for n in LESSONS)}"
            " (or a second copy)",
            file=sys.stderr,
        )
    if not students:
        print(
            f"q1course grade: no submissions in {args.submissions} (expected a folder or a "
            "notebook per "
            f"student); {out} not written",
            file=sys.stderr,
        )
        return 1
    if args.no_sandbox:
        print(
            "q1course grade: WARNING: --no-sandbox: the students' code runs as you, with your "
            "files and "
            "network; grades are only as honest as the students",
            file=sys.stderr,
        )
    else:
        from . import sandbox

        try:
            sandbox.check()
        except sandbox.Unavailable as error:
            print(f"q1course grade: {error}", file=sys.stderr)
            return 2
    feedback_dir = Path(args.feedback) if args.feedback else out.with_name(out.stem + "_feedback")
    feedback_dir.mkdir(parents=True, exist_ok=True)
    rows, old_columns = read_gradebook(out)
    had_rows = bool(rows)
    known = columns(LESSONS)
    task_columns = [c for c in known if c in set(columns(lessons)) | set(old_columns)]
    # Resume per student and lesson: what an earlier run graded stays, the rest is graded now;
    # --regrade grades the chosen lessons of the students found again, and only those cells change.
    todo = {}  # student -> {lesson: notebook or None (not submitted)}
    for s, found in students.items():
        done = set() if args.regrade else graded_lessons(rows.get(s, {}))
        todo_lessons = {lesson: found.get(lesson) for lesson in lessons if lesson not in done}
        if todo_lessons:
            todo[s] = todo_lessons
    jobs = [
        (s, lesson, path) for s, found in todo.items() for lesson, path in found.items() if path
    ]
    results = {s: {} for s in todo}
    lock = threading.Lock()
    started = time.monotonic()
    root = Path(args.submissions).resolve()

    def finish(student):
        """Write the student's row and feedback with what is known so far (atomically, both).

        A feedback file that cannot be written costs that student's feedback only (said on
        stderr); the row is still written.
        """
        feedback = feedback_dir / f"{student}.txt"
        try:
            old = feedback.read_text(encoding="utf-8") if feedback.exists() else ""
        except (OSError, ValueError):
            old = ""
        row, text = student_row(student, results[student], rows.get(student), old)
        try:
            _atomic_write(feedback, lambda handle: handle.write(text))
        except OSError as error:
            print(f"q1course grade: feedback of {student} not written: {error}", file=sys.stderr)
        rows[student] = row
        write_gradebook(out, rows, task_columns)

    for student, found in todo.items():  # lessons not submitted: known at once
        results[student].update(
            {lesson: {"missing": "not submitted"} for lesson, path in found.items() if not path}
        )
        if results[student]:
            finish(student)
    graded = 0
    previous = (
        signal.signal(signal.SIGTERM, _stop)
        if threading.current_thread() is threading.main_thread()
        else None
    )
    scratch = tempfile.TemporaryDirectory(prefix="q1grade-batch-")
    from tqdm import tqdm

    pool = None
    _STOPPING.clear()
    try:
        try:
            editions = (
                {}
                if args.no_sandbox
                else _editions({lesson for _, lesson, _ in jobs}, scratch.name)
            )
        except (
            ValueError
        ) as error:  # a task's forbidden path the edition cannot hide: the grader's bug
            print(
                f"q1course grade: cannot build the student edition of q1course: {error}",
                file=sys.stderr,
            )
            return 2
        pool = ThreadPoolExecutor(max_workers=args.jobs)
        with tqdm(total=len(jobs), unit="nb", desc="grading", file=sys.stderr, disable=None) as bar:
            futures = {}
            for s, lesson, path in jobs:
                limits = {
                    "timeout": args.timeout,
                    "cell_timeout": args.cell_timeout,
                    "call_timeout": args.call_timeout,
                    "cases": cases,
                    "no_sandbox": args.no_sandbox,
                    "edition": editions.get(lesson),
                    "folder": root / s if real_folder(root / s) else None,
                }
                futures[pool.submit(_run_worker, path, lesson, limits)] = (s, lesson)
            try:
                for future in as_completed(futures):
                    student, lesson = futures[future]
                    with lock:
                        results[student][lesson] = future.result()
                        graded += "failed" not in results[student][lesson]
                        finish(student)
                    bar.update(1)
            finally:
                pool.shutdown(wait=False, cancel_futures=True)
    except (KeyboardInterrupt, _Stop):
        with _RUNNING_LOCK:
            _STOPPING.set()
            for pgid in list(_RUNNING):
                _kill_group(pgid)
        if pool is not None:
            pool.shutdown(wait=True)
        print(
            f"q1course grade: interrupted; {out} holds what finished, run the same command "
            "to go on",
            file=sys.stderr,
        )
        return 130
    finally:
        scratch.cleanup()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    seconds = time.monotonic() - started
    failed = len(jobs) - graded
    kept = f"; the other grades already in {out} kept" if had_rows else ""
    print(
        f"graded {graded} notebooks of {len(todo)} students in {seconds:.1f} s"
        f"{f' ({failed} could not be graded: run again to retry)' if failed else ''}{kept}; "
        f"gradebook: {out}, feedback: {feedback_dir}/"
    )
    return 0
