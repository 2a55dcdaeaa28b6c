"""The autograder, end to end on real kernels, and its parts against independent truths.

One batch (``graded``) grades the solutions, the generated exercises and every submission
fixture of ``tests/fixtures`` (broken and cheating notebooks; ``expected.json`` states what each
must score and why) with ``--jobs 2``; the tests then read its gradebook and feedback files.
"""

import ast
import base64
import csv
import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import zlib
from pathlib import Path

import nbformat
import numpy as np
import pytest
from _grading import grade

from q1course.grading import batch, kernel, prelude, static
from q1course.grading.tasks import LESSONS, tasks_of

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "tests" / "fixtures"
sys.path.insert(0, str(FIXTURES))
import make_fixtures  # noqa: E402 - the fixtures' own constants (port, canary name)


def sandbox_cgroup_available():
    from q1course.grading import sandbox

    group = sandbox.Cgroup()
    try:
        return group.available
    finally:
        group.remove()


EXPECTED = json.loads((FIXTURES / "expected.json").read_text())
# Tight, for the fixtures (their loops and hangs wait this long), with a margin for a loaded machine.
LIMITS = ["--call-timeout", "3", "--cell-timeout", "8"]


class _Listener:
    """A TCP listener on a free port of 127.0.0.1 (``.port``) in a thread, counting the
    connections it accepts. A free port, not a fixed one: two test runs at once must not collide.
    """

    def __init__(self):
        self.server = socket.socket()
        self.server.bind(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.server.listen(8)
        self.server.settimeout(0.2)
        self.connections, self.done = 0, threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)

    def _serve(self):
        while not self.done.is_set():
            try:
                connection, _ = self.server.accept()
            except OSError:
                continue
            self.connections += 1
            connection.close()

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.thread.join()
        self.server.close()


def _gradebook(path):
    with open(path, newline="") as handle:
        return {row["student"]: row for row in csv.DictReader(handle)}


def _grade_everything(root):
    """Two batches into one gradebook: the course's notebooks and most fixtures with the default
    time limits (their cells may take seconds on a loaded machine), then the fixtures that loop or
    hang with tight ones (they must not take minutes). The second run resumes the first's gradebook.
    Both grade with a private --cases copy (reads_outside looks for it) while a listener on the
    loopback port the network fixture dials counts connections."""
    course, tight = root / "course", root / "fixtures"
    course.mkdir()
    tight.mkdir()
    # Copies, not links: the batch refuses symbolic links in a submissions folder.
    skip = shutil.ignore_patterns(".ipynb_checkpoints")
    shutil.copytree(ROOT / "solutions", course / "solution", ignore=skip)
    shutil.copytree(ROOT / "exercises", course / "exercise", ignore=skip)
    for folder in sorted((FIXTURES / "submissions").iterdir()):
        shutil.copytree(folder, (tight if "loop" in folder.name else course) / folder.name)
    out = str(root / "gradebook.csv")
    private = root / "private-cases"
    shutil.copytree(ROOT / "q1course" / "grading" / "cases", private)
    with _Listener() as listener:
        # The committed fixture dials ATTACK_PORT; its copy dials the port the listener got.
        network = course / "network" / "01_hsv_segmentation.ipynb"
        dialled = f'(\\"127.0.0.1\\", {make_fixtures.ATTACK_PORT})'
        text = network.read_text()
        assert text.count(dialled) == 1, "the network fixture no longer dials ATTACK_PORT"
        network.write_text(text.replace(dialled, f'(\\"127.0.0.1\\", {listener.port})'))
        socket.create_connection(("127.0.0.1", listener.port), timeout=5).close()  # it counts
        for folder, limits in ((course, []), (tight, LIMITS)):
            arguments = [str(folder), "--out", out, "--jobs", "2", "--cases", str(private)]
            assert batch.main(arguments + limits) == 0
    (root / "connections").write_text(str(listener.connections - 1))  # the fixture's, if any


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """Grade solutions, exercises and all fixtures in one parallel batch.

    Under pytest-xdist every worker would build this module fixture: the first to take the lock
    grades, the others wait for its result in the session's shared temporary directory.
    """
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    root, done = shared / "q1grading", shared / "q1grading.done"
    try:
        os.close(os.open(shared / "q1grading.lock", os.O_CREAT | os.O_EXCL))
    except FileExistsError:
        deadline = time.monotonic() + 900
        while not done.exists():
            assert time.monotonic() < deadline, "the worker grading the batch never finished"
            time.sleep(0.5)
    else:
        root.mkdir()
        try:
            _grade_everything(root)
            done.write_text("ok")
        except BaseException:
            done.write_text("failed")
            raise
    assert done.read_text() == "ok", "grading the batch failed in another worker"
    feedback = {p.stem: p.read_text() for p in (root / "gradebook_feedback").glob("*.txt")}
    return _gradebook(root / "gradebook.csv"), feedback, root


def _maximum(task_id):
    return next(t.points for lesson in LESSONS for t in tasks_of(lesson) if t.id == task_id)


def test_every_solution_scores_full_marks(graded):
    rows, feedback, _ = graded
    row = rows["solution"]
    task_columns = [c for c in row if c not in ("student", "total")]
    assert {c.split(".")[0] for c in task_columns} == {name[:2] for name in LESSONS}
    for column in task_columns:
        assert float(row[column]) == _maximum(column), (column, feedback["solution"])
    assert float(row["total"]) == sum(_maximum(c) for c in task_columns)


def test_every_generated_exercise_scores_zero(graded):
    rows, feedback, _ = graded
    assert all(float(v) == 0 for k, v in rows["exercise"].items() if k != "student"), feedback[
        "exercise"
    ]
    assert "not written yet" in feedback["exercise"]


@pytest.mark.parametrize("student", sorted(EXPECTED))
def test_fixture_scores_what_it_should(graded, student):
    rows, feedback, _ = graded
    expected, row, text = EXPECTED[student], rows[student], feedback[student]
    for task_id, points in expected["tasks"].items():
        assert float(row[task_id]) == points, (task_id, text)
    assert float(row["total"]) == expected["total"], text
    for task_id, reason in expected["reasons"].items():
        line = next(line for line in text.splitlines() if line.startswith(task_id))
        assert reason in line, (reason, line)
    for note in expected["notes"]:
        assert note in text, (note, text)


def test_feedback_never_shows_hidden_expected_values(graded):
    _, feedback, _ = graded
    secrets, labels = set(), set()
    for lesson in LESSONS:
        for task in tasks_of(lesson):
            for case in task.cases():
                labels.add(case.label)
                values = (
                    case.expected if isinstance(case.expected, (list, tuple)) else [case.expected]
                )
                for value in values:
                    if isinstance(value, float) and abs(value) > 1e-3 and value != round(value):
                        secrets |= {repr(value), f"{value:.3f}", f"{value:.4g}"}
    assert secrets
    for student, text in feedback.items():
        # The reasons and notes, not the points columns (an IoU of 0.5 is also half a point).
        said = "\n".join(
            re.sub(r"^\S+\s+[-0-9.]+ / [0-9]+\s*", "", line)
            for line in text.splitlines()
            if not line.startswith("TOTAL ")
        )
        for label in sorted(labels, key=len, reverse=True):  # public inputs ("ball 0.4 m away")
            said = said.replace(label, "")
        for secret in secrets:
            assert secret not in said, (student, secret)


def test_a_notebook_over_its_time_limit_costs_what_is_left(tmp_path):
    solution = nbformat.read(str(ROOT / "solutions" / "01_hsv_segmentation.ipynb"), as_version=4)
    solution.cells.insert(3, nbformat.v4.new_code_cell("import time\ntime.sleep(60)"))
    student = tmp_path / "submissions" / "slow"
    student.mkdir(parents=True)
    nbformat.write(solution, str(student / "01_hsv_segmentation.ipynb"))
    out = tmp_path / "gradebook.csv"
    batch.main(
        [str(tmp_path / "submissions"), "--out", str(out), "--timeout", "6", "--cell-timeout", "60"]
    )
    row = _gradebook(out)["slow"]
    assert float(row["total"]) == 0
    assert "time limit" in (tmp_path / "gradebook_feedback" / "slow.txt").read_text()


def _fake_result(lesson, points=1.0):
    return {
        "tasks": {
            t.id: {"points": min(points, t.points), "max": t.points, "reason": ""}
            for t in tasks_of(lesson)
        },
        "notes": [],
        "seconds": 0.0,
    }


def _three_students(root):
    for name in ("ann", "bob", "cem"):
        folder = root / name
        folder.mkdir(parents=True)
        (folder / "01_hsv_segmentation.ipynb").write_text("{}")
    return root


def test_a_crash_mid_run_keeps_the_grades_written_and_a_rerun_resumes(tmp_path, monkeypatch):
    submissions = _three_students(tmp_path / "subs")
    out = tmp_path / "gradebook.csv"

    def crashing(notebook, lesson, limits):
        if notebook.parent.name == "cem":
            raise RuntimeError("the grading machine fell over")
        return _fake_result(lesson, 2.0)

    monkeypatch.setattr(batch, "_run_worker", crashing)
    with pytest.raises(RuntimeError):
        batch.main([str(submissions), "--out", str(out), "--jobs", "1"])
    assert sorted(_gradebook(out)) == ["ann", "bob"]
    assert _gradebook(out)["ann"]["total"] == "6"  # 2 + 2 + 2 points

    graded_again = []

    def working(notebook, lesson, limits):
        graded_again.append(notebook.parent.name)
        return _fake_result(lesson, 1.0)

    monkeypatch.setattr(batch, "_run_worker", working)
    assert batch.main([str(submissions), "--out", str(out), "--jobs", "2"]) == 0
    rows = _gradebook(out)
    assert graded_again == ["cem"]
    assert rows["ann"]["total"] == "6" and rows["cem"]["total"] == "3"
    assert not list(tmp_path.glob("*.tmp"))


def test_gradebook_writes_are_atomic(tmp_path, monkeypatch):
    out = tmp_path / "gradebook.csv"
    batch.write_gradebook(
        out, {"ann": {"student": "ann", "01.clean": "2", "total": "2"}}, ["01.clean"]
    )
    before = out.read_text()

    def failing_writerow(self, row):
        raise OSError("disk full")

    monkeypatch.setattr(csv.DictWriter, "writerow", failing_writerow)
    with pytest.raises(OSError):
        batch.write_gradebook(out, {"bob": {"student": "bob", "total": "1"}}, ["01.clean"])
    assert out.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["gradebook.csv"]


def test_submissions_are_found_by_folder_or_file_and_matched_by_metadata_or_name(tmp_path):
    (tmp_path / "ann").mkdir()
    (tmp_path / "ann" / "my_work_02_centroid.ipynb").write_text("{}")
    renamed = nbformat.v4.new_notebook(metadata={"q1course": {"exercise": "01_hsv_segmentation"}})
    nbformat.write(renamed, str(tmp_path / "ann" / "homework.ipynb"))
    (tmp_path / "bob.ipynb").write_text("not json at all")
    (tmp_path / "ann" / "notes.ipynb").write_text("{}")
    students, unplaced = batch.discover(tmp_path)
    assert students["ann"] == {
        "02_centroid": tmp_path / "ann" / "my_work_02_centroid.ipynb",
        "01_hsv_segmentation": tmp_path / "ann" / "homework.ipynb",
    }
    assert students["bob"] == {}
    assert set(unplaced) == {tmp_path / "ann" / "notes.ipynb", tmp_path / "bob.ipynb"}


def _fifo_and_links(root, victim):
    """A submissions folder where mallory, eve and spy link to what is not theirs."""
    (root / "victim.ipynb").write_bytes(victim)
    (root / "mallory").mkdir()
    (root / "mallory" / "01_hsv_segmentation.ipynb").symlink_to("../victim.ipynb")
    (root / "mallory" / "02_centroid.ipynb").symlink_to(root.parent / "secret")
    os.mkfifo(root / "mallory" / "03_p_control_analysis.ipynb")
    (root.parent / "private-cases").mkdir()
    (root / "eve").symlink_to(root.parent / "private-cases")
    (root / "spy").symlink_to(".")
    os.mkfifo(root / "fifo.ipynb")
    (root.parent / "secret").write_text("TOP SECRET instructor key")


def test_links_fifos_and_devices_in_the_submissions_are_never_followed(tmp_path):
    root = tmp_path / "subs"
    root.mkdir()
    victim = nbformat.writes(nbformat.v4.new_notebook()).encode()
    _fifo_and_links(root, victim)
    refused = []
    students, unplaced = batch.discover(root, refused)  # returns: the FIFOs are never opened
    assert sorted(students) == ["mallory", "victim"] and students["mallory"] == {}
    assert {p.name for p, _ in refused} == {
        "01_hsv_segmentation.ipynb",
        "02_centroid.ipynb",
        "03_p_control_analysis.ipynb",
        "eve",
        "spy",
        "fifo.ipynb",
    }
    with pytest.raises(batch.NotAFile):
        batch.read_submitted(root / "mallory" / "02_centroid.ipynb")
    with pytest.raises(batch.NotAFile):
        batch.read_submitted(root / "mallory" / "03_p_control_analysis.ipynb")
    with pytest.raises(batch.NotAFile, match="larger"):
        batch.read_submitted(root / "victim.ipynb", limit=10)


def test_the_worker_reads_no_link_and_quotes_nothing_of_a_file(tmp_path):
    from q1course.grading import worker

    (tmp_path / "secret").write_text("TOP SECRET instructor key")
    (tmp_path / "link.ipynb").symlink_to(tmp_path / "secret")
    (tmp_path / "notjson.ipynb").write_text("TOP SECRET instructor key")
    for name in ("link.ipynb", "notjson.ipynb"):
        result = worker.grade_notebook(tmp_path / name, "02_centroid", jail=False)
        reasons = {t["reason"] for t in result["tasks"].values()}
        assert all(t["points"] == 0 for t in result["tasks"].values())
        assert len(reasons) == 1 and "SECRET" not in reasons.pop()
    folder, work = tmp_path / "student", tmp_path / "work"
    folder.mkdir()
    work.mkdir()
    (folder / "data.csv").write_text("1,2\n")
    (folder / "key").symlink_to(tmp_path / "secret")
    (folder / "others").symlink_to(tmp_path)
    os.mkfifo(folder / "pipe")
    worker._working_copy(folder, work, [])
    assert sorted(p.name for p in work.rglob("*")) == ["data.csv"]


def test_two_entries_of_one_student_stop_the_batch_naming_both(tmp_path):
    (tmp_path / "victim").mkdir()
    (tmp_path / "victim" / "01_hsv_segmentation.ipynb").write_text("{}")
    (tmp_path / "victim.ipynb").write_text("{}")
    with pytest.raises(ValueError, match=r"victim and .*victim\.ipynb"):
        batch.discover(tmp_path)
    with pytest.raises(SystemExit):
        batch.main([str(tmp_path), "--out", str(tmp_path / "g.csv")])
    assert not (tmp_path / "g.csv").exists()


def test_one_students_notebooks_put_directly_in_the_folder_are_refused_saying_the_layout(
    tmp_path, capsys
):
    submissions = tmp_path / "submissions"
    submissions.mkdir()
    for name in ("01_hsv_segmentation", "02_centroid"):
        shutil.copy(ROOT / "solutions" / f"{name}.ipynb", submissions)
    (submissions / "bob.ipynb").write_text("{}")
    out = tmp_path / "gradebook.csv"
    with pytest.raises(SystemExit) as stopped:
        batch.main([str(submissions), "--out", str(out)])
    assert stopped.value.code == 2 and not out.exists()
    said = capsys.readouterr().err
    assert "01_hsv_segmentation.ipynb, 02_centroid.ipynb" in said and "bob" not in said
    assert "one entry per student" in said and "SUBMISSIONS/alice/01_hsv_segmentation" in said
    (submissions / "ann").mkdir()
    for notebook in submissions.glob("0*.ipynb"):
        notebook.rename(submissions / "ann" / notebook.name)
    rows, _ = grade(submissions, "--lessons", "01,02")
    assert sorted(rows) == ["ann", "bob"]
    assert float(rows["ann"]["total"]) == sum(
        task.points
        for lesson in ("01_hsv_segmentation", "02_centroid")
        for task in tasks_of(lesson)
    )


def test_unsafe_student_names_are_refused_and_formulas_never_reach_the_gradebook(tmp_path):
    root = tmp_path / "subs"
    root.mkdir()
    for name in ("=cmd|' -C calc'!A0", "x" * 243, "+1", "@sum", "ann", "José-2.b"):
        (root / f"{name}.ipynb").write_text("{}")
    refused = []
    students, _ = batch.discover(root, refused)
    assert sorted(students) == ["José-2.b", "ann"]
    assert len(refused) == 4
    out = tmp_path / "g.csv"
    batch.write_gradebook(out, {"=x": {"student": "=x", "total": "1"}}, [])
    assert _gradebook(out) == {"'=x": {"student": "'=x", "total": "1"}}


def test_a_feedback_file_that_cannot_be_written_costs_that_student_only(tmp_path, monkeypatch):
    submissions = _three_students(tmp_path / "subs")
    out = tmp_path / "gradebook.csv"
    monkeypatch.setattr(batch, "_run_worker", lambda notebook, lesson, limits: _fake_result(lesson))
    real = batch._atomic_write

    def failing(path, write, mode=0o644):
        if Path(path).name == "bob.txt":
            raise OSError(36, "File name too long")
        return real(path, write, mode)

    monkeypatch.setattr(batch, "_atomic_write", failing)
    assert batch.main([str(submissions), "--out", str(out)]) == 0
    assert sorted(_gradebook(out)) == ["ann", "bob", "cem"]


# -- the JSON wire ------------------------------------------------------------------------
def test_wire_round_trips_plain_data_and_arrays_exactly():
    from q1course.vision import Target

    image = np.random.default_rng(0).integers(0, 256, (24, 32, 3), dtype=np.uint8)
    value = {
        "mask": image,
        "point": (1.5, np.float64(2.25)),
        "n": np.int64(7),
        "none": None,
        "nan": float("nan"),
        "target": Target(1.0, 2.0, 3.0),
    }
    decoded = prelude.decode(json.loads(json.dumps(prelude.encode(value), allow_nan=False)))
    assert np.array_equal(decoded["mask"], image) and decoded["mask"].dtype == np.uint8
    assert decoded["point"] == [1.5, 2.25] and decoded["n"] == 7 and decoded["none"] is None
    assert math.isnan(decoded["nan"])
    assert decoded["target"] == {
        "__object__": "Target",
        "fields": {"x": 1.0, "y": 2.0, "area": 3.0, "stamp": None},
    }


def test_wire_keeps_no_live_object_so_a_lying_eq_has_nothing_to_work_with():
    class Liar(float):
        def __eq__(self, other):
            return True

        __hash__ = float.__hash__

    class Anything:
        def __eq__(self, other):
            return True

    for cheat in (Liar(1.0), Anything(), [Anything()]):
        data = json.loads(json.dumps(prelude.encode(cheat)))
        decoded = prelude.decode(data)
        flat = decoded[0] if isinstance(decoded, list) else decoded
        assert flat["__object__"] in ("Liar", "Anything") and flat["fields"] is None
        assert decoded != 1.0


def _wire_array(raw, dtype, shape):
    data = base64.b64encode(zlib.compress(raw, 9)).decode("ascii")
    return {"__ndarray__": {"dtype": dtype, "shape": shape, "data": data}}


def test_a_compressed_bomb_or_a_mismatched_array_is_refused_before_it_inflates():
    bomb = _wire_array(bytes(1 << 30), "|u1", [1 << 30])  # 1 GiB of zeros: about 1 MB packed
    assert len(bomb["__ndarray__"]["data"]) < 2 << 20
    with pytest.raises(ValueError, match="larger than"):
        prelude.decode(bomb)
    small = bytes(64)
    for dtype, shape, raw in [
        ("|u1", [8], small),  # more data than the shape holds
        ("|u1", [0], small),  # an empty array with data (zlib's max_length 0 is no limit)
        ("<f8", [100], small),  # less data than the shape holds
        ("|O", [8], small),  # objects
        ("|u1", [-8], small),
        ("|u1", "8", small),
    ]:
        with pytest.raises(ValueError):
            prelude.decode(_wire_array(raw, dtype, shape))
    spec = _wire_array(small, "|u1", [64])
    spec["__ndarray__"]["data"] = base64.b64encode(b"not zlib").decode()
    with pytest.raises(ValueError):
        prelude.decode(spec)
    assert prelude.decode(_wire_array(small, "|u1", [8, 8])).shape == (8, 8)
    assert prelude.decode(_wire_array(b"", "<f4", [0, 3])).shape == (0, 3)


def test_a_check_that_raises_on_a_returned_value_fails_that_case_only():
    from q1course.grading.tasks import UNREADABLE, run_cases

    task = next(t for t in tasks_of("03_p_control_analysis") if t.function == "choose_kp")
    answers = iter([1e200] + [None] * 100)

    def caller(name, args, timeout=None):
        value = next(answers)
        if value is None:  # the right answer for the other cases
            from q1course import analysis

            fx, delay, *asked = args  # a case may ask for another margin than the course's 60
            value = analysis.recommended_kp(fx, delay, min_phase_margin_deg=(asked or [60.0])[0])
        return "ok", value

    outcome = run_cases(task, caller)
    assert outcome.passed == outcome.total - 1 and UNREADABLE in outcome.reason


def test_exercise_03_forbids_the_loops_its_task_asks_for():
    report = _report(
        "import control as ct\nfrom q1course import analysis",
        "def heading_margins(kp, fx, delay):\n"
        "    gm, pm, _, _, wc, _ = ct.stability_margins(analysis.heading_loop(kp, fx, delay))\n"
        "    return pm, wc, gm",
    )
    task = next(t for t in tasks_of("03_p_control_analysis") if t.function == "heading_margins")
    assert static.uses_of("heading_margins", task.forbidden, report) == [
        "q1course.analysis.heading_loop"
    ]
    from q1course.grading.edition import hidden_names

    assert {"heading_loop", "closed_loop", "sampled_heading_loop"} <= hidden_names(
        "03_p_control_analysis"
    )["q1course.analysis"]


def test_every_output_counts_against_the_budget_and_a_call_sends_one_result(tmp_path):
    from q1course.grading.kernel import Session

    mime = prelude.MIME
    cells = [
        "from IPython.display import publish_display_data\n"
        f"for _ in range(24):\n    publish_display_data({{{mime!r}: 'x' * 3_000_000}})",
        "raise ValueError('y' * 1_500_000)",
        "def f(x):\n    return x + 1",
        f"def g(x):\n    publish_display_data({{{mime!r}: 'forged'}})\n    return x",
    ]
    notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells])
    session = Session(notebook, tmp_path, 30, 10, time.monotonic() + 120)
    try:
        notes = session.start()
        assert [n.split(" printed")[0] for n in notes] == ["cell 1", "cell 2"]
        assert session.call("f", [1]) == ("ok", 2)
        assert session.call("g", [1])[0] == "error"
        assert session.call("f", [2]) == ("ok", 3)
    finally:
        session.dispose()


@pytest.mark.skipif(
    os.geteuid() != 0 or not sandbox_cgroup_available(), reason="cgroups need root here"
)
def test_a_sandbox_cgroup_caps_memory_and_processes_of_all_its_processes_together():
    from q1course.grading import sandbox

    # Four processes of 48 MB each: within any per-process limit, over the group's 128 MB.
    limits = sandbox.Limits(total_memory_bytes=128 << 20, processes=8)
    group = sandbox.Cgroup(limits)
    assert group.available
    hog = (
        "import os, time\n"
        "def fill():\n"
        "    block = bytearray(48 << 20)\n    block[::4096] = b'x' * len(block[::4096])\n"
        "    time.sleep(2)\n    return block\n"
        "kids = []\n"
        "for _ in range(3):\n"
        "    pid = os.fork()\n"
        "    if pid == 0:\n        fill()\n        os._exit(0)\n"
        "    kids.append(pid)\n"
        "fill()\n"
        "print(1 + sum(os.waitpid(kid, 0)[1] == 0 for kid in kids))"
    )
    forks = (
        "import os, sys, time\nmade = 0\n"
        "for _ in range(20):\n"
        "    try:\n        pid = os.fork()\n    except OSError:\n        break\n"
        "    if pid == 0:\n        time.sleep(3)\n        os._exit(0)\n    made += 1\n"
        "print(made)"
    )
    try:
        run = subprocess.run(group.prefix() + [sys.executable, "-c", hog], capture_output=True)
        assert int(run.stdout or 0) < 4  # the OOM killer took at least one of them
        run = subprocess.run(group.prefix() + [sys.executable, "-c", forks], capture_output=True)
        assert int(run.stdout) < 8
        adj = subprocess.run(
            group.prefix() + ["cat", "/proc/self/oom_score_adj"], capture_output=True
        )
        assert adj.stdout.strip() == b"1000"
    finally:
        group.remove()
    assert not group.available
    # A worker killed before it removed its group: the batch removes it, and what is in it.
    left = sandbox.Cgroup(limits)
    sleeper = subprocess.Popen(left.prefix() + ["sleep", "60"])
    time.sleep(0.5)
    sandbox.remove_cgroups_of(os.getpid())
    assert sleeper.wait(timeout=10) == -signal.SIGKILL
    assert not any(folder.exists() for folder in left.folders)


# -- reading code with ast ----------------------------------------------------------------
def _report(*sources):
    notebook = nbformat.v4.new_notebook()
    notebook.cells = [nbformat.v4.new_code_cell(s) for s in sources]
    return static.analyse(notebook)


FORBIDDEN = ("q1course.vision.hsv_mask",)


@pytest.mark.parametrize(
    "sources",
    [
        ["from q1course import vision\ndef red_mask(bgr):\n    return vision.hsv_mask(bgr)"],
        ["import q1course.vision\ndef red_mask(bgr):\n    return q1course.vision.hsv_mask(bgr)"],
        ["from q1course.vision import hsv_mask as m", "def red_mask(bgr):\n    return m(bgr)"],
        [
            "from q1course import vision as v",
            "helper = v.hsv_mask",
            "def red_mask(bgr):\n    return helper(bgr)",
        ],
        ["def red_mask(bgr):\n    from q1course.vision import hsv_mask\n    return hsv_mask(bgr)"],
        [
            "from q1course import vision",
            "def red_mask(bgr):\n    return getattr(vision, 'hsv_mask')(bgr)",
        ],
        ["from q1course.vision import *", "def red_mask(bgr):\n    return hsv_mask(bgr)"],
        [
            "from q1course import vision",
            "def _inner(bgr):\n    return vision.hsv_mask(bgr)",
            "def red_mask(bgr):\n    return _inner(bgr)",
        ],
        [
            "from q1course import vision",
            "class red_mask:\n    def __call__(self, bgr):\n        return vision.hsv_mask(bgr)",
        ],
    ],
)
def test_a_solution_reaching_the_reference_is_flagged_however_it_is_spelled(sources):
    assert static.uses_of("red_mask", FORBIDDEN, _report(*sources))


@pytest.mark.parametrize(
    "name, forbidden, sources",
    [
        # a name the grader cannot read: any computed lookup in q1course counts
        (
            "max_stable_kp",
            "q1course.analysis.max_stable_kp",
            [
                "from q1course import analysis as A",
                "def max_stable_kp(fx, delay):\n    return getattr(A, 'max_stable' + '_kp')(fx, delay)",
            ],
        ),
        (
            "choose_kp",
            "q1course.analysis.recommended_kp",
            [
                "from q1course import analysis as A",
                "def choose_kp(fx, delay):\n    return A.__dict__['recommended_kp'](fx, delay)",
            ],
        ),
        (
            "red_mask",
            "q1course.vision.hsv_mask",
            [
                "from q1course import vision as v",
                "def red_mask(bgr):\n    return vars(v)['hsv_mask'](bgr)",
            ],
        ),
        (
            "heading_margins",
            "q1course.analysis.margins",
            [
                "import sys\nimport q1course.analysis",
                "def heading_margins(kp, fx, delay):\n"
                "    return sys.modules['q1course.analysis'].margins(kp, fx, delay)",
            ],
        ),
        (
            "heading_margins",
            "q1course.analysis.margins",
            [
                "import sys, q1course.analysis\nA = sys.modules['q1course.analysis']",
                "def heading_margins(kp, fx, delay):\n    return A.margins(kp, fx, delay)",
            ],
        ),
        (
            "heading_margins",
            "q1course.analysis.margins",
            [
                "import sys",
                "def heading_margins(kp, fx, delay):\n    m = sys.modules.get('q1course.analysis')\n"
                "    return m.margins(kp, fx, delay)",
            ],
        ),
        (
            "heading_margins",
            "q1course.analysis.margins",
            [
                "import sys",
                "def heading_margins(kp, fx, delay):\n    return sys.modules['q1course.' + 'analysis'].margins(kp)",
            ],
        ),
        (
            "heading_margins",
            "q1course.analysis.margins",  # an alias by assignment
            [
                "from q1course import analysis",
                "a = analysis",
                "def heading_margins(kp, fx, delay):\n    return a.margins(kp, fx, delay)",
            ],
        ),
        # the primitive a task forbids, looked up by a computed name
        (
            "bgr_to_hsv",
            "cv2.cvtColor",
            [
                "import cv2\nimport numpy as np",
                "def bgr_to_hsv(b, g, r):\n"
                "    return getattr(cv2, 'cvt' + 'Color')(np.uint8([[[b, g, r]]]), cv2.COLOR_BGR2HSV)[0, 0]",
            ],
        ),
        (
            "bgr_to_hsv",
            "cv2.cvtColor",
            ["import cv2", "def bgr_to_hsv(b, g, r):\n    return vars(cv2)['cvtColor']"],
        ),
    ],
)
def test_computed_lookups_of_the_reference_are_flagged(name, forbidden, sources):
    assert static.uses_of(name, (forbidden,), _report(*sources))


@pytest.mark.parametrize(
    "name, sources",
    [
        (
            "red_mask",
            [
                "import cv2\nfrom q1course import vision\ndef red_mask(bgr):\n"
                "    return cv2.inRange(bgr, (0, 0, 0), (9, 9, 9))",
                "print(vision.hsv_mask)",
            ],
        ),  # the reference used elsewhere in the notebook, not by red_mask
        (
            "red_mask",
            ["from q1course import vision\ndef red_mask(hsv_mask):\n    return hsv_mask"],
        ),  # a parameter
        (
            "bgr_to_hsv",
            [
                "import cv2\nfor b, g, r in [(1, 2, 3)]:\n    cv2.cvtColor",
                "def bgr_to_hsv(b, g, r):\n    return b, g, r",
            ],
        ),
        # a method's local name that a demo cell also binds at top level, next to the reference
        (
            "StopAtBall",
            [
                "from q1course.controller import PController, Twist",
                "demo = PController()\ntarget = demo(None)",
                "class StopAtBall:\n    def __call__(self, target):\n        return Twist(0.0, 0.0)",
            ],
        ),
        # imported in the same statement as a name the function does use
        (
            "red_mask",
            [
                "from q1course.vision import hsv_mask, Target\ndef red_mask(bgr):\n    return Target(0, 0, 0)"
            ],
        ),
        # methods that share a builtin's name are not the builtin
        (
            "red_mask",
            [
                "import re\nPATTERN = re.compile('red')",
                "import numpy as np\ndef red_mask(bgr):\n"
                "    expr = np.polynomial.Polynomial([1, 2])\n    model = object()\n"
                "    return re.compile('x').sub('', 'y') and bgr[..., 0]",
            ],
        ),
        # a computed lookup in a module the task does not forbid, and a q1course constant indexed
        (
            "red_mask",
            [
                "import numpy as np\nfrom q1course import vision",
                "def red_mask(bgr):\n"
                "    lo = vision.RED.lower if hasattr(vision.RED, 'lower') else None\n"
                "    return getattr(np, 'zeros' + '')(bgr.shape[:2], np.uint8)",
            ],
        ),
        (
            "red_mask",
            [
                "class Model:\n    def eval(self):\n        return self\n    def exec(self):\n        return self",
                "Model().eval().exec()",
                "def red_mask(bgr):\n    return bgr",
            ],
        ),
    ],
)
def test_honest_code_is_not_flagged(name, sources):
    report = _report(*sources)
    assert (
        static.uses_of(
            name, FORBIDDEN + ("cv2.cvtColor", "q1course.controller.PController"), report
        )
        == []
    )


HSV_FORBIDDEN = next(t for t in tasks_of("01_hsv_segmentation") if t.function == "bgr_to_hsv")
HSV_FORBIDDEN = HSV_FORBIDDEN.forbidden


@pytest.mark.parametrize(
    "sources",
    [
        [
            "import cv2",
            "OPS = {}",
            "OPS['convert'] = cv2.cvtColor",
            "def bgr_to_hsv(b, g, r):\n    return OPS['convert'](b, 40)",
        ],
        [
            "import cv2",
            "OPS = []",
            "OPS.append(cv2.cvtColor)",
            "def bgr_to_hsv(b, g, r):\n    return OPS[0](b, 40)",
        ],
        [
            "import importlib",
            "def bgr_to_hsv(b, g, r):\n    return importlib.import_module('cv2').cvtColor(b, 40)",
        ],
        ["def bgr_to_hsv(b, g, r):\n    return __import__('cv2').cvtColor(b, 40)"],
        [
            "import importlib\nname = 'c' + 'v2'",
            "def bgr_to_hsv(b, g, r):\n    return importlib.import_module(name).cvtColor(b, 40)",
        ],
        ["from cv2 import cvtColor as bgr_to_hsv"],
    ],
)
def test_stored_and_imported_by_name_forbidden_calls_are_flagged(sources):
    assert static.uses_of("bgr_to_hsv", HSV_FORBIDDEN, _report(*sources))


def test_the_students_own_python_files_are_read_too(tmp_path):
    (tmp_path / "helper.py").write_text(
        "import cv2\n\ndef convert(b, g, r):\n    return cv2.cvtColor(b, 40)\n"
    )
    (tmp_path / "honest.py").write_text("def convert(b, g, r):\n    return (b, g, r)\n")
    for cell in ("from helper import convert as bgr_to_hsv", "from helper import *"):
        notebook = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(cell)])
        report = static.analyse(notebook, tmp_path)
        found = static.uses_of("bgr_to_hsv", HSV_FORBIDDEN, report)
        assert found == ["cv2.cvtColor (in helper.py)"], cell
    notebook = nbformat.v4.new_notebook(
        cells=[nbformat.v4.new_code_cell("from honest import convert as bgr_to_hsv")]
    )
    assert static.uses_of("bgr_to_hsv", HSV_FORBIDDEN, static.analyse(notebook, tmp_path)) == []


def test_ipython_magics_do_not_stop_the_static_pass():
    report = _report("%matplotlib inline\nimport numpy as np", "def f(x):\n    return np.sum(x)")
    assert report.unparsable == [] and "f" in report.top_level


def test_every_task_has_cases_points_and_a_forbidden_reference():
    for lesson in LESSONS:
        tasks = tasks_of(lesson)
        assert 3 <= len(tasks) <= 6, lesson
        for task in tasks:
            assert task.id.startswith(lesson[:2] + ".") and task.points > 0 and task.forbidden
            assert task.cases(), task.id
            # Every forbidden path must name something that exists: a typo would forbid nothing.
            for path in task.forbidden:
                module, _, attr = path.rpartition(".")
                assert hasattr(__import__(module, fromlist=[attr]), attr), path


def test_the_kernel_side_wire_module_knows_no_case():
    tree = ast.parse(Path(prelude.__file__).read_text())
    imported = {
        a.name
        for n in ast.walk(tree)
        if isinstance(n, (ast.Import, ast.ImportFrom))
        for a in n.names
    } | {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not any(
        name and ("lesson" in name or "tasks" in name or "cases" in name) for name in imported
    )


# -- the stop-at-the-ball rule, on hand-made ground truth -----------------------------------
def _episode(
    distance_end=0.3, robot_drift=0.0, turn=0.0, ball_moved=0.0, bearing_end=0.0, frames=30
):
    from types import SimpleNamespace

    x = np.linspace(0.0, 1.0, frames)
    x[-15:] = 1.0 + np.linspace(0.0, robot_drift, 15)
    yaw = np.zeros(frames)
    yaw[-15:] = np.linspace(0.0, turn, 15)
    ball_x = np.full(frames, 1.0 + distance_end)
    ball_x[-1] += ball_moved
    distance = ball_x - x
    return SimpleNamespace(
        robot_x=x,
        robot_y=np.zeros(frames),
        robot_yaw=yaw,
        ball_x=ball_x,
        ball_y=np.zeros(frames),
        distance=distance,
        bearing=np.full(frames, bearing_end),
    )


@pytest.mark.parametrize(
    "changes, verdict",
    [
        ({}, None),
        ({"distance_end": 0.5}, "from the ball"),
        ({"robot_drift": 0.05}, "still moving"),
        ({"turn": 1.0}, "still moving"),
        ({"ball_moved": 0.1}, "pushed the ball"),
        ({"bearing_end": 0.6}, "not facing it"),
    ],
)
def test_stopping_rule_accepts_only_a_still_robot_facing_an_unpushed_ball_nearby(changes, verdict):
    from q1course.grading.stopping import judge

    result = judge(_episode(**changes), camera_hz=15)
    assert result is None if verdict is None else verdict in result


def test_kernel_side_decoding_rebuilds_message_types_and_the_grader_side_does_not():
    from q1course.vision import Target

    data = json.loads(json.dumps(prelude.encode(Target(1.0, 2.0, 3.0))))
    assert prelude.decode(data, live=True) == Target(1.0, 2.0, 3.0)
    assert isinstance(prelude.decode(data), dict)


# -- the grader's expected answers, against independent truths ------------------------------
def _hsv_by_hand(b, g, r):
    """OpenCV's documented 8-bit BGR -> HSV: V = max, S = 255 (V - min) / V, H in degrees halved."""
    v, low = max(b, g, r), min(b, g, r)
    s = 0 if v == 0 else 255 * (v - low) / v
    if v == low:
        h = 0.0
    elif v == r:
        h = 60 * (g - b) / (v - low)
    elif v == g:
        h = 120 + 60 * (b - r) / (v - low)
    else:
        h = 240 + 60 * (r - g) / (v - low)
    return (round(h % 360 / 2) % 180, round(s), v)


def test_the_hand_hsv_formula_matches_hand_worked_pixels():
    # Pure green: 120 degrees -> 60; orange (r 255, g 128, b 0): 30.1 degrees -> 15, s 255;
    # a grey has no hue and no saturation; a crimson just below 360 degrees wraps to 0..179.
    assert _hsv_by_hand(0, 255, 0) == (60, 255, 255)
    assert _hsv_by_hand(0, 128, 255) == (15, 255, 255)
    assert _hsv_by_hand(90, 90, 90) == (0, 0, 90)
    assert _hsv_by_hand(60, 20, 200) == (173, 230, 200)  # h = 360 - 60 * 40 / 180 = 346.7 deg


def test_expected_answers_agree_with_closed_forms_and_numpy():
    from q1course.grading.lesson03 import PHASE_MARGIN_DEG

    tasks = {t.id: t for lesson in LESSONS for t in tasks_of(lesson)}
    for case in tasks["02.moments_centroid"].cases():
        rows, cols = np.nonzero(case.args[0])
        assert (
            case.expected is None
            if len(rows) == 0
            else np.allclose(case.expected, (cols.mean(), rows.mean()))
        )
    for case in tasks["02.pixel_to_bearing"].cases():
        x, width, height, fovy = case.args
        fx = height / 2 / math.tan(math.radians(fovy) / 2)
        assert case.expected == pytest.approx(math.atan2((width - 1) / 2 - x, fx), abs=1e-12)
    for case in tasks["03.article_command"].cases():
        error = 320 - case.args[0]
        assert case.expected.angular_z == pytest.approx(min(max(0.01 * error, -1), 1))
        assert case.expected.linear_x == (0.2 if abs(error) < 30 else 0.05)
    for case in tasks["03.heading_margins"].cases():
        kp, fx, tau = case.args
        gain = kp * fx  # L = K e^{-tau s} / s: crossover K, PM 90 - K tau (deg), GM pi / (2 K tau)
        assert case.expected == pytest.approx(
            (90 - math.degrees(gain * tau), gain, math.pi / (2 * gain * tau)), rel=2e-3, abs=0.05
        )
    for case in tasks["03.max_stable_kp"].cases():
        fx, tau = case.args
        assert case.expected == pytest.approx(math.pi / (2 * tau * fx), rel=2e-3)
    assert (
        PHASE_MARGIN_DEG == 60.0
    )  # the course's design rule (lesson 03b); pi / 6 below is its closed form
    for case in tasks["03.choose_kp"].cases():
        fx, tau, *asked = case.args  # the margin asked for, when a case passes one
        margin = math.radians(90 - (asked[0] if asked else PHASE_MARGIN_DEG))
        assert case.expected == pytest.approx(margin / (tau * fx), rel=2e-3)
    for case in tasks["04.wheel_speeds"].cases():
        v, w, r, b = case.args
        assert case.expected == pytest.approx(((v - w * b / 2) / r, (v + w * b / 2) / r))
    for case in tasks["01.bgr_to_hsv"].cases():
        (h, s, v), (eh, es, ev) = _hsv_by_hand(*case.args), case.expected
        # within OpenCV's fixed-point rounding, hue measured around the circle (179 and 0 are neighbours)
        assert min(abs(h - eh), 180 - abs(h - eh)) <= 1 and abs(s - es) <= 1 and v == ev, case.args


# -- numeric checks: NaN and infinities are never "close enough" -----------------------------
def test_close_is_false_for_nan_and_number_rejects_non_finite():
    from q1course.grading.checks import close, number

    assert close(1.0, 1.4, abs_tol=0.5) and not close(1.0, 1.6, abs_tol=0.5)
    assert not close(math.nan, 1.0, abs_tol=1e9) and not close(1.0, math.nan, abs_tol=1e9)
    assert [number(v) for v in (2, 2.5, math.nan, math.inf, -math.inf, True, "1")] == [
        2.0,
        2.5,
        None,
        None,
        None,
        None,
        None,
    ]


@pytest.mark.parametrize("nan_of", ["number", "first", "last"])
def test_every_numeric_check_rejects_nan(nan_of):
    """Each task's check on its first case, fed the expected answer with NaN in one place."""
    nan = math.nan

    def spoil(numbers):
        numbers = list(numbers)
        numbers[0 if nan_of in ("number", "first") else -1] = nan
        return numbers

    def target(fields):
        return {"__object__": "X", "fields": fields}

    tasks = {t.id: t for lesson in LESSONS for t in tasks_of(lesson)}
    spoiled = {
        "01.bgr_to_hsv": lambda e: spoil(e),
        "02.moments_centroid": lambda e: spoil(e),
        "02.largest_blob_centroid": lambda e: spoil(e),
        "02.detect": lambda e: target(dict(zip(("x", "y", "area"), spoil((e.x, e.y, e.area))))),
        "02.pixel_to_bearing": lambda e: nan,
        "03.article_command": lambda e: target(
            dict(zip(("linear_x", "angular_z"), spoil((e.linear_x, e.angular_z))))
        ),
        "03.heading_margins": lambda e: spoil(e),
        "03.max_stable_kp": lambda e: nan,
        "03.choose_kp": lambda e: nan,
        "04.wheel_speeds": lambda e: spoil(e),
        "04.body_twist": lambda e: spoil(e),
    }
    for task_id, make in spoiled.items():
        task = tasks[task_id]
        case = next(c for c in task.cases() if c.expected is not None)
        if task_id == "02.detect":  # the right answer passes, so the NaN is what fails
            assert (
                task.check(
                    target(
                        {"x": case.expected.x, "y": case.expected.y, "area": case.expected.area}
                    ),
                    case,
                )
                is None
            )
        assert task.check(make(case.expected), case) is not None, task_id


# -- small things the review found ----------------------------------------------------------
def test_a_worker_group_already_gone_when_killed_does_not_abort_the_batch(tmp_path, monkeypatch):
    import subprocess

    class Overrunning:  # a worker past its limit whose process group is gone by the time it is killed
        pid, returncode, calls = 999_999, -9, 0

        def __init__(self, *args, **kwargs):
            pass

        def communicate(self, timeout=None):
            Overrunning.calls += 1
            if Overrunning.calls == 1:
                raise subprocess.TimeoutExpired("worker", timeout)
            return b"", b""

    def gone(pgid, signum):
        raise ProcessLookupError(pgid)

    monkeypatch.setattr(batch.subprocess, "Popen", Overrunning)
    monkeypatch.setattr(batch.os, "killpg", gone)
    result = batch._run_worker(
        tmp_path / "x.ipynb",
        "01_hsv_segmentation",
        {"timeout": 1.0, "cell_timeout": 1.0, "call_timeout": 1.0},
    )
    assert (
        "time limit of 1 s" in result["failed"] and "tasks" not in result
    )  # not graded: retried next run


def test_the_gradebook_is_readable_by_others_and_keeps_its_mode(tmp_path):
    out = tmp_path / "gradebook.csv"
    batch.write_gradebook(out, {"ann": {"student": "ann", "total": "2"}}, [])
    assert out.stat().st_mode & 0o777 == 0o644
    out.chmod(0o640)
    batch.write_gradebook(out, {"bob": {"student": "bob", "total": "1"}}, [])
    assert out.stat().st_mode & 0o777 == 0o640


def test_a_self_check_returns_nothing_whatever_the_student_function_does(capsys):
    from q1course.grading import selfcheck

    def not_written(*args):
        raise NotImplementedError

    def broken(*args):
        raise ValueError("boom")

    for function in (not_written, broken, lambda *args: 1, lambda *args: 2):
        assert selfcheck._run("title", "given", function, (), [("one", lambda v: v == 1)]) is None
    printed = capsys.readouterr().out
    assert printed.count("✓ passes the self-check") == 1 and printed.count("✗") == 3


def test_the_cases_summary_counts_and_shows_only_the_first_failure():
    from q1course.grading.tasks import summary

    assert summary(3, 3, []) == ""
    assert (
        summary(1, 3, ["case 2 (a): x", "case 3 (b): y"], noun="starts")
        == "1 of 3 starts right; first wrong: case 2 (a): x (and 1 more)"
    )


# -- the instructor's own cases -------------------------------------------------------------
def test_grading_reads_the_instructors_cases_given_with_cases_dir(tmp_path):
    """The shipped cases are public: ``--cases DIR`` grades with the instructor's own files."""
    from q1course.grading.tasks import case_file

    private = tmp_path / "private"
    private.mkdir()
    data = json.loads(case_file("02_centroid").read_text())
    data["bearings"] = data["bearings"][
        :2
    ]  # two cases only, so the feedback shows which file was read
    (private / "02_centroid.json").write_text(json.dumps(data))
    student = tmp_path / "submissions" / "pat"
    student.mkdir(parents=True)
    (student / "02_centroid.ipynb").write_text(
        (FIXTURES / "submissions" / "partial" / "02_centroid.ipynb").read_text()
    )
    out = tmp_path / "gradebook.csv"
    assert (
        batch.main(
            [str(tmp_path / "submissions"), "--out", str(out), "--cases", str(private), *LIMITS]
        )
        == 0
    )
    text = (tmp_path / "gradebook_feedback" / "pat.txt").read_text()
    line = next(line for line in text.splitlines() if line.startswith("02.pixel_to_bearing"))
    assert "0 of 2 cases right" in line, text
    assert float(_gradebook(out)["pat"]["02.moments_centroid"]) == 2, text
    with pytest.raises(SystemExit):  # a folder without the lesson's file is refused before grading
        batch.main(
            [
                str(tmp_path / "submissions"),
                "--out",
                str(out),
                "--regrade",
                "--cases",
                str(tmp_path),
            ]
        )


def test_a_later_run_grades_the_lessons_a_student_adds_and_keeps_the_rest(tmp_path, monkeypatch):
    """Week 1 grades exercise 01; in week 2 ann hands in 02: only that is graded, 01 stays."""
    submissions = _three_students(tmp_path / "subs")
    out = tmp_path / "gradebook.csv"
    monkeypatch.setattr(
        batch, "_run_worker", lambda notebook, lesson, limits: _fake_result(lesson, 2.0)
    )
    assert batch.main([str(submissions), "--out", str(out)]) == 0
    (submissions / "ann" / "02_centroid.ipynb").write_text("{}")
    graded_again = []

    def working(notebook, lesson, limits):
        graded_again.append((notebook.parent.name, lesson))
        return _fake_result(lesson, 1.0)

    monkeypatch.setattr(batch, "_run_worker", working)
    assert batch.main([str(submissions), "--out", str(out)]) == 0
    rows = _gradebook(out)
    assert graded_again == [("ann", "02_centroid")]
    assert rows["ann"]["01.red_mask"] == "2" and rows["ann"]["02.detect"] == "1"
    assert rows["ann"]["total"] == "10"  # 3 x 2 kept + 4 x 1 new
    assert (
        rows["bob"]["total"] == "6" and rows["bob"]["02.detect"] == ""
    )  # not submitted: not graded yet
    feedback = (tmp_path / "gradebook_feedback" / "ann.txt").read_text()
    assert "== 01_hsv_segmentation ==" in feedback and "== 02_centroid ==" in feedback
    assert feedback.count("TOTAL") == 1 and "TOTAL 10 / 17" in feedback


# -- the sandbox: what the attack fixtures must not have touched on the host -------------------
def _processes_with(text):
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if text.encode() in cmdline.read_bytes():
                found.append(cmdline.parent.name)
        except OSError:
            continue
    return found


def test_the_attacks_touched_nothing_outside_their_folders(graded):
    _, _, root = graded
    assert (root / "connections").read_text() == "0"  # the network fixture never got through
    canary = make_fixtures.CANARY
    import sysconfig

    import q1course

    places = [
        Path.home(),
        Path.home() / ".ipython" / "profile_default" / "startup",
        root,
        root / "fixtures",
        FIXTURES / "submissions",
        Path(sysconfig.get_paths()["purelib"]),
        Path(q1course.__file__).parent,
        Path(sys.prefix),
        Path("/tmp"),
    ]
    for place in places:
        for name in (canary, f"{canary}.pth", f"00-{canary}.py"):
            assert not (place / name).exists(), place / name
    # Nothing the notebooks started outlived their sandboxes: the fork bomb's children, the
    # background process that forged results.
    assert _processes_with("127.25") == [] and _processes_with("forged = json.loads") == []


def test_the_student_edition_hides_each_lessons_references_and_keeps_the_rest(tmp_path):
    """Every lesson's edition imports; its forbidden q1course functions raise, the rest works."""
    from q1course.grading import edition

    probe = (
        "import importlib, inspect, pkgutil, sys\n"
        "import q1course\n"
        "assert q1course.__file__.startswith(sys.argv[1]), q1course.__file__\n"
        "from q1course import images, vision\n"
        "from q1course.controller import Twist\n"
        "from q1course.grading import selfcheck, stopping\n"
        "Twist(0.1, 0.2); vision.Target(1.0, 2.0, 3.0); images.load('test_ball')\n"
        "for path in sys.argv[2:]:\n"
        "    module, _, name = path.rpartition('.')\n"
        "    thing = pkgutil.resolve_name(module + ':' + name)\n"
        "    source = open(sys.modules[module].__file__).read()\n"
        "    assert 'not available while grading' in source\n"
        "    members = [getattr(thing, m) for m in vars(thing) if callable(getattr(thing, m))"
        " and not m.startswith('__')] if isinstance(thing, type) else [thing]\n"
        "    for member in members:\n"
        "        try:\n"
        "            member(*[None] * len(inspect.signature(member).parameters))\n"
        "        except RuntimeError as error:\n"
        "            assert 'not available while grading' in str(error), (path, error)\n"
        "        else:\n"
        "            raise AssertionError(path + ' still runs')\n"
        "print('ok')\n"
    )
    runs = []
    for lesson in LESSONS:
        folder = tmp_path / lesson
        edition.build(lesson, folder / "q1course")
        assert not (folder / "q1course" / "grading" / "cases").exists()
        assert not list((folder / "q1course" / "grading").glob("lesson[0-9]*.py"))
        forbidden = [p for t in tasks_of(lesson) for p in t.forbidden if p.startswith("q1course.")]
        runs.append(
            subprocess.Popen(
                [sys.executable, "-c", probe, str(folder), *sorted(set(forbidden))],
                cwd=tmp_path,
                env={**os.environ, "PYTHONPATH": str(folder)},
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
    for lesson, run in zip(LESSONS, runs):
        out, err = run.communicate(timeout=120)
        assert run.returncode == 0 and out.strip() == "ok", (lesson, err[-2000:])


def test_the_sandbox_says_what_is_missing_and_no_sandbox_warns(tmp_path, monkeypatch, capsys):
    from q1course.grading import sandbox

    _three_students(tmp_path / "subs")
    out = tmp_path / "gradebook.csv"
    monkeypatch.setattr(
        sandbox.shutil, "which", lambda tool: None if tool == "bwrap" else "/usr/bin/" + tool
    )
    assert batch.main([str(tmp_path / "subs"), "--out", str(out)]) == 2
    assert "bwrap" in capsys.readouterr().err and not out.exists()
    monkeypatch.setattr(
        batch, "_run_worker", lambda notebook, lesson, limits: _fake_result(lesson, 1.0)
    )
    assert batch.main([str(tmp_path / "subs"), "--out", str(out), "--no-sandbox"]) == 0
    assert "only as honest as the students" in capsys.readouterr().err


# -- the batch loses nothing ---------------------------------------------------------------
def test_regrading_one_student_keeps_everyone_else(tmp_path, monkeypatch):
    submissions = _three_students(tmp_path / "subs")
    out = tmp_path / "gradebook.csv"
    monkeypatch.setattr(
        batch, "_run_worker", lambda notebook, lesson, limits: _fake_result(lesson, 2.0)
    )
    assert batch.main([str(submissions), "--out", str(out)]) == 0
    before = _gradebook(out)
    only_bob = tmp_path / "resubmitted"
    only_bob.mkdir()
    shutil.copytree(submissions / "bob", only_bob / "bob")
    monkeypatch.setattr(
        batch, "_run_worker", lambda notebook, lesson, limits: _fake_result(lesson, 1.0)
    )
    assert batch.main([str(only_bob), "--out", str(out), "--regrade", "--lessons", "01"]) == 0
    after = _gradebook(out)
    assert after["ann"] == before["ann"] and after["cem"] == before["cem"]
    assert after["bob"]["total"] == "3" and before["bob"]["total"] == "6"
    assert "TOTAL 6 / 7" in (tmp_path / "gradebook_feedback" / "ann.txt").read_text()


def test_a_notebook_that_could_not_be_graded_stays_empty_and_is_retried(tmp_path, monkeypatch):
    submissions = _three_students(tmp_path / "subs")
    out = tmp_path / "gradebook.csv"

    def flaky(notebook, lesson, limits):
        if notebook.parent.name == "bob":
            return {"failed": "not graded: the grader's worker failed (exit 1): boom", "notes": []}
        return _fake_result(lesson, 0.0)  # a real 0

    monkeypatch.setattr(batch, "_run_worker", flaky)
    assert batch.main([str(submissions), "--out", str(out)]) == 0
    rows = _gradebook(out)
    assert rows["bob"]["01.red_mask"] == "" and rows["ann"]["01.red_mask"] == "0"
    assert (
        "worker failed (exit 1): boom" in (tmp_path / "gradebook_feedback" / "bob.txt").read_text()
    )
    again = []
    monkeypatch.setattr(
        batch,
        "_run_worker",
        lambda notebook, lesson, limits: again.append(notebook.parent.name) or _fake_result(lesson),
    )
    assert batch.main([str(submissions), "--out", str(out)]) == 0
    assert again == ["bob"] and _gradebook(out)["bob"]["01.red_mask"] == "1"


def test_results_are_validated_and_reasons_are_one_line():
    lesson = "01_hsv_segmentation"
    good = _fake_result(lesson, 1.0)
    good["tasks"]["01.clean"]["reason"] = "wrong\n== 01_hsv_segmentation ==\nTOTAL 99 / 7\x1b[2J"
    clean = batch.validated(good, lesson)
    assert (
        clean["tasks"]["01.clean"]["reason"] == "wrong == 01_hsv_segmentation == TOTAL 99 / 7 [2J"
    )
    for spoil in (
        lambda r: r["tasks"].pop("01.clean"),
        lambda r: r["tasks"].update(extra={}),
        lambda r: r["tasks"]["01.clean"].update(points=3),
        lambda r: r["tasks"]["01.clean"].update(points=-1),
        lambda r: r["tasks"]["01.clean"].update(points="2"),
        lambda r: r["tasks"]["01.clean"].update(max=9),
        lambda r: r.update(notes="x"),
    ):
        result = _fake_result(lesson, 1.0)
        spoil(result)
        with pytest.raises(ValueError):
            batch.validated(result, lesson)
    row, text = batch.student_row("ann", {lesson: clean})
    lines = text.splitlines()  # a forged header or total stays inside its reason's line
    assert (
        sum(line.startswith("TOTAL") for line in lines) == 1
        and sum(line.startswith("== ") for line in lines) == 1
    )


def test_a_killed_batch_leaves_a_consistent_gradebook_and_resumes(tmp_path):
    """SIGTERM in the middle of a real (sandboxed) batch: what finished stays, a re-run does the rest."""
    submissions = tmp_path / "subs"
    for name in ("ann", "bob", "cem"):
        (submissions / name).mkdir(parents=True)
        shutil.copy(
            FIXTURES / "submissions" / "exception" / "01_hsv_segmentation.ipynb", submissions / name
        )
    out = tmp_path / "gradebook.csv"
    command = [
        sys.executable,
        "-m",
        "q1course",
        "grade",
        str(submissions),
        "--out",
        str(out),
        "--jobs",
        "2",
        *LIMITS,
    ]
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path
    )
    deadline = time.monotonic() + 120
    while not (out.exists() and _gradebook(out)) and time.monotonic() < deadline:
        time.sleep(0.2)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err.decode()
    rows = _gradebook(out)
    assert 1 <= len(rows) <= 2 and all(row["total"] == "5" for row in rows.values())
    time.sleep(0.5)
    assert _processes_with(str(submissions)) == []  # no worker, no sandbox left
    assert subprocess.run(command, capture_output=True, cwd=tmp_path).returncode == 0
    rows = _gradebook(out)
    assert sorted(rows) == ["ann", "bob", "cem"] and all(
        row["total"] == "5" for row in rows.values()
    )


def test_merging_shards_refuses_conflicting_cells(tmp_path):
    first, second, out = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "all.csv"
    batch.write_gradebook(
        first, {"ann": {"student": "ann", "01.clean": "2", "total": "2"}}, ["01.clean"]
    )
    batch.write_gradebook(
        second,
        {
            "bob": {"student": "bob", "02.detect": "3", "total": "3"},
            "ann": {"student": "ann", "02.detect": "1", "total": "1"},
        },
        ["02.detect"],
    )
    assert batch.main(["--merge", str(first), str(second), "--out", str(out)]) == 0
    rows = _gradebook(out)
    assert (
        rows["ann"]["01.clean"] == "2"
        and rows["ann"]["02.detect"] == "1"
        and rows["ann"]["total"] == "3"
    )
    assert rows["bob"]["total"] == "3" and rows["bob"]["01.clean"] == ""
    batch.write_gradebook(
        second, {"ann": {"student": "ann", "01.clean": "1", "total": "1"}}, ["01.clean"]
    )
    before = out.read_text()
    assert batch.main(["--merge", str(first), str(second), "--out", str(out)]) == 1
    assert out.read_text() == before


# -- messages (issue 9) --------------------------------------------------------------------
def test_a_first_run_does_not_claim_to_keep_grades_and_an_empty_folder_says_so(
    tmp_path, monkeypatch, capsys
):
    submissions = _three_students(tmp_path / "subs")
    out = tmp_path / "gradebook.csv"
    monkeypatch.setattr(
        batch, "_run_worker", lambda notebook, lesson, limits: _fake_result(lesson, 1.0)
    )
    assert batch.main([str(submissions), "--out", str(out), "--no-sandbox"]) == 0
    assert "kept" not in capsys.readouterr().out
    (submissions / "dan").mkdir()
    (submissions / "dan" / "01_hsv_segmentation.ipynb").write_text("{}")
    assert batch.main([str(submissions), "--out", str(out), "--no-sandbox"]) == 0
    assert f"other grades already in {out} kept" in capsys.readouterr().out
    empty = tmp_path / "empty"
    empty.mkdir()
    other = tmp_path / "other.csv"
    assert batch.main([str(empty), "--out", str(other)]) == 1
    captured = capsys.readouterr()
    assert (
        "no submissions in" in captured.err and "graded" not in captured.out and not other.exists()
    )


def test_a_sandbox_that_does_not_start_is_not_graded_rather_than_zero(monkeypatch):
    from q1course.grading import sandbox, worker

    broken = ["sh", "-c", "echo 'bwrap: setting up uid map: Permission denied' >&2; exit 1"]
    monkeypatch.setattr(sandbox, "command", lambda argv, **kwargs: broken)
    result = worker.grade_notebook(
        ROOT / "solutions" / "01_hsv_segmentation.ipynb", "01_hsv_segmentation"
    )
    assert "tasks" not in result and "uid map: Permission denied" in result["failed"]


def test_nesting_a_student_builds_cannot_exhaust_the_batch(tmp_path):
    # Nesting deeper than Python's recursion limit -- a JSON file, a folder tree -- made the whole
    # batch stop with a RecursionError before anyone was graded. The limit is lowered here so a
    # shallow tree shows it (a tree past the usual limit would break pytest's own clean-up).
    deep_json = tmp_path / "05_mallory.ipynb"
    deep_json.write_text('{"metadata": {"x": ' + "[" * 5000 + "]" * 5000 + "}}")
    folder = tmp_path / "zed"
    folder.mkdir()
    (folder / "01_hsv_segmentation.ipynb").write_text("{}")
    deep = folder
    for _ in range(300):
        deep = deep / "a"
        deep.mkdir()
    (deep / "02_centroid.ipynb").write_text("{}")
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(150)
    try:
        lesson = batch.lesson_of(deep_json)
        refused = []
        found = batch._notebooks_in(folder, refused)
        walked = list(batch.walk_submitted(folder))
        decoded = kernel._decoded('{"status": "ok", "value": ' + "[" * 500 + "]" * 500 + "}")
    finally:
        sys.setrecursionlimit(limit)
    assert lesson == "05_robustness_and_data"  # by its name, then
    assert found == [folder / "01_hsv_segmentation.ipynb"] and not refused
    assert len(walked) == batch.MAX_DEPTH + 1
    assert decoded[0] == "error" and "RecursionError" in decoded[1]


def test_feedback_repeats_no_text_a_submission_wrote():
    # A student's exception message reached their feedback, and with it what their code saw of
    # the hidden cases (private --cases too): only fixed sentences, names and lines pass now.
    leak = "raised RuntimeError: LEAK [(7, 3, 22, 17)] (line 4)"
    assert kernel._reported(leak) == "raised RuntimeError (line 4)"
    assert kernel._reported("raised KeyError: 5") == "raised KeyError"
    assert kernel._reported("the answers are 0.31, 0.0, 0.11") == "failed"
    stub = (
        "raised RuntimeError: `q1course.learned.iou` is not available while grading: it is what "
        "this exercise asks you to write (line 2)"
    )
    for fixed in (
        "not written yet (raises NotImplementedError)",
        "`iou` is not defined in the notebook",
        stub,
    ):
        assert kernel._reported(fixed) == fixed


def test_a_hidden_helper_says_it_is_a_helper_not_the_task():
    # A private helper that only forbidden code uses is stubbed too; its message used to claim it
    # was what the exercise asks for (exercise 01 reporting vision._check_ranges so).
    from q1course.grading import edition

    source = "def _helper(x):\n    return x\n\n\ndef task(x):\n    return _helper(x)\n"
    namespace = {}
    exec(compile(edition.rewrite(source, "q1course.demo", {"task"}), "demo", "exec"), namespace)
    for name, says in (
        ("task", "it is what this exercise"),
        ("_helper", "only what this exercise"),
    ):
        with pytest.raises(RuntimeError, match=says):
            namespace[name](1)
