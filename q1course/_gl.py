"""Choose MuJoCo's OpenGL backend once, before mujoco is imported.

MuJoCo reads ``MUJOCO_GL`` at import time. An explicit value wins; otherwise glfw where a
display exists (and always on macOS/Windows), else EGL (headless, Mesa's llvmpipe without a
GPU), else OSMesa. Without any of them rendering cannot work, and we say which packages to install.
"""

import ctypes
import ctypes.util
import os
import sys

DEBIAN_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri"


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


def choose_backend():
    """Set ``MUJOCO_GL`` if the user has not, and return the backend name.

    Returns
    -------
    str
        ``"glfw"``, ``"egl"`` or ``"osmesa"`` (or whatever the user set).

    Raises
    ------
    RenderingUnavailable
        When no display, EGL or OSMesa library is available.
    """
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        return chosen
    if sys.platform in ("darwin", "win32") or os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        chosen = "glfw"
    elif _loadable("EGL"):
        chosen = "egl"
    elif _loadable("OSMesa"):
        chosen = "osmesa"
    else:
        raise RenderingUnavailable(
            "MuJoCo cannot render here: there is no display and neither EGL nor OSMesa was found. "
            f"On Debian/Ubuntu install them with: sudo apt-get install {DEBIAN_PACKAGES} "
            "(or set MUJOCO_GL yourself)."
        )
    os.environ["MUJOCO_GL"] = chosen
    return chosen
