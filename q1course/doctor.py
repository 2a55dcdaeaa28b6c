"""``q1course doctor``: is this machine ready for the course?

Prints the versions of the course's libraries, the OpenGL backend chosen for MuJoCo, one test
render from the robot camera with its time, and a PASS/FAIL line per check.
"""

import argparse
import importlib.metadata
import platform
import sys
import time
from dataclasses import dataclass

from q1course import ASSETS

PACKAGES = (
    "numpy",
    "opencv-python-headless",
    "mujoco",
    "control",
    "scipy",
    "matplotlib",
    "mediapy",
    "imageio-ffmpeg",
    "tqdm",
    "nbclient",
    "jupyterlab",
    "nbval",
)


@dataclass(frozen=True)
class Check:
    """One line of the doctor's report."""

    name: str
    ok: bool
    detail: str


def _versions():
    found = []
    for package in PACKAGES:
        try:
            found.append(f"{package} {importlib.metadata.version(package)}")
        except importlib.metadata.PackageNotFoundError:
            found.append(f"{package} MISSING")
    return found


def run_checks():
    """Run every check and return them as a list of :class:`Check` (stops after a failed render)."""
    checks = [Check("python >= 3.10", sys.version_info >= (3, 10), platform.python_version())]
    versions = _versions()
    missing = [v for v in versions if v.endswith("MISSING")]
    checks.append(Check("packages installed", not missing, ", ".join(versions)))
    model = ASSETS / "models" / "arena.xml"
    checks.append(Check("course assets found", model.exists(), str(ASSETS)))
    try:
        from q1course import _gl

        backend = _gl.choose_backend()
        checks.append(Check("OpenGL backend for MuJoCo", True, f"MUJOCO_GL={backend}"))
    except _gl.RenderingUnavailable as error:
        checks.append(Check("OpenGL backend for MuJoCo", False, str(error)))
        return checks
    try:
        from q1course import vision
        from q1course.sim import World

        with World(seed=0) as world:
            world.render()  # the first frame also creates the GL context; time the second
            start = time.perf_counter()
            image = world.render()
            elapsed = time.perf_counter() - start
            seen = world.ball_mask().any()
            target = vision.find_target(image)
        checks.append(
            Check(
                "robot camera renders",
                image.shape == (480, 640, 3) and image.std() > 1,
                f"640x480 frame in {elapsed * 1e3:.1f} ms",
            )
        )
        checks.append(
            Check(
                "red ball detected in the first frame",
                seen and target is not None,
                "no target" if target is None else f"at pixel ({target.x:.0f}, {target.y:.0f})",
            )
        )
        from q1course import troubleshoot  # lesson 8: masses, inertias, timestep, gain

        checks += [Check(*finding) for finding in troubleshoot.doctor_checks()]
    except Exception as error:  # the doctor reports any failure instead of crashing
        checks.append(Check("robot camera renders", False, f"{type(error).__name__}: {error}"))
    return checks


def print_report(checks, file=None):
    """Print one ``PASS``/``FAIL`` line per check."""
    for check in checks:
        print(
            f"{'PASS' if check.ok else 'FAIL'}  {check.name}: {check.detail}",
            file=file or sys.stdout,
        )


def main(argv=None):
    """Entry point of ``q1course doctor``; returns the exit status (0 when every check passes)."""
    argparse.ArgumentParser(prog="q1course doctor", description=__doc__.splitlines()[0]).parse_args(
        argv
    )
    checks = run_checks()
    print_report(checks)
    ok = all(check.ok for check in checks)
    print("All checks passed." if ok else "Some checks failed: see the FAIL lines above.")
    return 0 if ok else 1
