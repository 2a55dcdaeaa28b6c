"""Choose MuJoCo's OpenGL backend before any test module imports mujoco."""

from q1course import _gl

_gl.choose_backend()
