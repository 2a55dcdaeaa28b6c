"""q1course works from a normal (non-editable) install: build the wheel, install it into a fresh
venv, and use it from a folder that is not the checkout.

The fresh venv gets only the wheel; the course's dependencies come from this venv's site-packages,
listed in a ``.pth`` file, which puts them *after* the fresh venv's own site-packages (where the
wheel's q1course is) and, being a plain path, does not run this venv's editable-install hook. So
q1course can only come from the wheel. About 15 s, offline.
"""

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from q1course import images, vision

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "q1course"

USE_IT = """
import q1course
from q1course import ASSETS, images, vision
from q1course.sim import World

with World(seed=3) as world:
    image = world.render()
    seen = world.ball_mask().any()
print(q1course.__file__)
print(image.shape, bool(seen))
print(vision.find_target(images.load("test_ball")))
"""


def _run(command, cwd, env, timeout=180):
    run = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert run.returncode == 0, f"{command}\n{run.stdout}\n{run.stderr}"
    return run


def _data_files():
    """Every file q1course needs at run time: its assets and the grader's public cases."""
    files = [p for p in (PACKAGE / "assets").rglob("*") if p.is_file()]
    files += (PACKAGE / "grading" / "cases").glob("*.json")
    return sorted(p.relative_to(ROOT).as_posix() for p in files if "__pycache__" not in p.parts)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(fresh venv's python, its bin folder, the wheel, a clean environment, a working folder)."""
    tmp = tmp_path_factory.mktemp("wheel")
    # Build from a copy: pip builds in the source tree, and build/ or *.egg-info must not appear
    # in the checkout (other tests run beside this one).
    source = tmp / "source"
    source.mkdir()
    shutil.copy(ROOT / "pyproject.toml", source)
    shutil.copy(ROOT / "README.md", source)
    shutil.copytree(PACKAGE, source / "q1course", ignore=shutil.ignore_patterns("__pycache__"))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MUJOCO_GL")}
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-w",
            str(tmp / "dist"),
            str(source),
        ],
        tmp,
        env,
    )
    (wheel,) = (tmp / "dist").glob("q1course-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp, env)
    python = venv / "bin" / "python"
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(python),
            "install",
            "-q",
            "--no-deps",
            "--no-index",
            str(wheel),
        ],
        tmp,
        env,
    )
    site = Path(
        _run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], tmp, env
        ).stdout.strip()
    )
    (site / "course_dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    work = tmp / "elsewhere"
    work.mkdir()
    return python, venv / "bin", wheel, env, work


def test_the_wheel_holds_every_runtime_file(installed):
    _, _, wheel, _, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [name for name in _data_files() if name not in names]
    assert not missing, (
        f"package data left out of the wheel (add a glob to pyproject.toml): {missing}"
    )
    assert not any(name.startswith(("tests/", "notebooks/", "assets/")) for name in names)


def test_world_and_detector_run_from_the_installed_wheel(installed):
    python, _, _, env, work = installed
    lines = _run([str(python), "-c", USE_IT], work, env).stdout.splitlines()
    location = Path(lines[0])
    assert location.is_relative_to(python.parent.parent) and not location.is_relative_to(ROOT)
    # The packaged image, read by the installed code, gives what the checkout's gives.
    expected = vision.find_target(images.load("test_ball"))
    assert expected is not None
    assert lines[1:] == ["(480, 640, 3) True", repr(expected)]


def test_doctor_passes_from_the_installed_wheel(installed):
    _, bin_folder, _, env, work = installed
    run = _run([str(bin_folder / "q1course"), "doctor"], work, env)
    assert "All checks passed." in run.stdout and "FAIL" not in run.stdout
    assert str(bin_folder.parent) in run.stdout  # the assets found are the installed ones
    assert run.stderr == ""
