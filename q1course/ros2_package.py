"""The article's ROS 2 package ``q1_color_follower``, written out from q1course.

``q1course ros2-package DIR`` writes an ament_python package into ``DIR/src/q1_color_follower``
(``DIR`` is the colcon workspace, the article's ``~/q1_ws``)::

    package.xml                      format 3: rclpy, cv_bridge, sensor_msgs, geometry_msgs, ...
    setup.py, setup.cfg              the article's data files and console scripts
    resource/q1_color_follower       the ament index marker
    q1_color_follower/color_detector.py, simple_controller.py   thin rclpy adapters
    launch/color_follower.launch.py  both nodes, the parameters file
    config/q1_follower.yaml          lesson 8's parameters file (validated first)
    README.md                        build and test commands (the article's, corrected)

The files are package data (``q1course/assets/ros2/q1_color_follower``) copied as they are; the
parameters file is the one given (default lesson 8's :data:`q1course.params.DEFAULT_PATH`),
checked with :func:`q1course.params.load` so a package is never written with a bad one. The
nodes import :mod:`q1course.ros2_nodes`, where their logic lives and is tested without ROS.
"""

import argparse
import shutil
import sys
from pathlib import Path

from q1course import ASSETS
from q1course import params as _params

PACKAGE = "q1_color_follower"
"""The package's name (the article's)."""

TEMPLATE = ASSETS / "ros2" / PACKAGE
"""The package's files as shipped with q1course (all but ``config/``)."""


def _template_files():
    return sorted(
        p
        for p in TEMPLATE.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"
    )


def write_package(workspace, params_file=None, *, overwrite=False):
    """Write the package into ``workspace/src/q1_color_follower``.

    Parameters
    ----------
    workspace : str or Path
        The colcon workspace folder (created, with ``src/``, if missing; its parent must exist).
    params_file : str, Path or None
        The ROS 2 parameters file to install as ``config/q1_follower.yaml``; default lesson 8's.
    overwrite : bool
        Replace an existing ``src/q1_color_follower`` (default: refuse).

    Returns
    -------
    Path
        The package folder.

    Raises
    ------
    FileExistsError
        The package folder exists and ``overwrite`` is false.
    q1course.params.ParameterError
        The parameters file is not valid (named key, value, line).
    """
    workspace = Path(workspace).expanduser()
    if not workspace.parent.is_dir():
        raise FileNotFoundError(
            f"the workspace's parent folder {str(workspace.parent)!r} does not exist"
        )
    if workspace.exists() and not workspace.is_dir():
        raise NotADirectoryError(f"workspace {str(workspace)!r} is a file, not a folder")
    params_file = _params.DEFAULT_PATH if params_file is None else Path(params_file)
    _params.load(params_file)  # refuse to install a parameters file the nodes would reject
    target = workspace / "src" / PACKAGE
    if target.exists():
        if not overwrite:
            raise FileExistsError(
                f"{str(target)!r} already exists: remove it, or pass overwrite=True to replace it"
            )
        shutil.rmtree(target)
    for source in _template_files():
        destination = target / source.relative_to(TEMPLATE)
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, destination)
    (target / "config").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(params_file, target / "config" / "q1_follower.yaml")
    return target


def main(argv=None):
    """``q1course ros2-package DIR [--params FILE] [--force]``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="q1course ros2-package",
        description="Write the article's ROS 2 package q1_color_follower (ament_python: two "
        "nodes, launch file, parameters) into DIR/src/, ready for colcon build.",
    )
    parser.add_argument("workspace", metavar="DIR", help="colcon workspace, e.g. ~/q1_ws")
    parser.add_argument(
        "--params",
        default=None,
        help="ROS 2 parameters file to install (default lesson 8's q1_follower.yaml)",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing package folder")
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        target = write_package(args.workspace, args.params, overwrite=args.force)
    except FileExistsError:  # its message names the Python argument; here it is a flag
        target = Path(args.workspace).expanduser() / "src" / PACKAGE
        print(
            f"q1course ros2-package: error: {str(target)!r} already exists: remove it, or run "
            "again with --force to replace it",
            file=sys.stderr,
        )
        return 1
    except (OSError, _params.ParameterError) as err:
        print(f"q1course ros2-package: error: {err}", file=sys.stderr)
        return 1
    print(f"wrote {target}")
    print(
        f"next: cd {Path(args.workspace).expanduser()} && colcon build --packages-select "
        f"{PACKAGE} && source install/setup.bash  (see {target / 'README.md'})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
