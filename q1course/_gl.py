"""Choose MuJoCo's OpenGL backend once, before mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` at import time. An explicit value wins; otherwise glfw where a
display exists (and always on macOS/Windows), else EGL (headless, Mesa's llvmpipe without a
GPU), else OSMesa. Without any of them rendering cannot work, and we say which packages to install.
"""

import ctypes
import ctypes.util
import os
import sys

DEBIAN_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"


class RenderingUnavailable(RuntimeError):
    """No OpenGL backend MuJoCo could render with was found on this machine."""


def _loadable(library_name):
    path = ctypes.util.find_library(library_name)
    if path is None:
        return False
    try:
        ctypes.CDLL(path)
    except OSError:
        return False
    return True


def _has_display():
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def choose_backend():
    """Set ``MUJOCO_GL`` if the user has not, and return the backend name.

    Returns
    -------
    str
        ``"glfw"``, ``"egl"`` or ``"osmesa"`` (or whatever the user set).

    Raises
    ------
    RenderingUnavailable
        When no display, EGL or OSMesa library is available, or when mujoco was imported before
        this choice could be made and would render with the wrong backend.
    """
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        return chosen
    if "mujoco" in sys.modules and not (sys.platform in ("darwin", "win32") or _has_display()):
        raise RenderingUnavailable(
            "mujoco was imported before q1course could choose its OpenGL backend, so it will try "
            "a display that this machine does not have. Import q1course.sim before mujoco, or set "
            "MUJOCO_GL=egl "
            "in the environment before starting Python."
        )
    if sys.platform in ("darwin", "win32") or _has_display():
        chosen = "glfw"
    elif _loadable("EGL") and _loadable("OpenGL"):  # PyOpenGL's EGL platform needs libOpenGL too
        chosen = "egl"
    elif _loadable("OSMesa"):
        chosen = "osmesa"
    else:
        raise RenderingUnavailable(
            "MuJoCo cannot render here: there is no display and neither EGL (with libOpenGL) "
            "nor OSMesa "
            "was found. "
            f"On Debian/Ubuntu install them with: sudo apt-get install {DEBIAN_PACKAGES} "
            "(or set MUJOCO_GL yourself)."
        )
    os.environ["MUJOCO_GL"] = chosen
    return chosen
