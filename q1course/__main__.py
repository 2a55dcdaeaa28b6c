"""The ``q1course`` command: ``doctor``, ``follow``, ``grade``, ``exercises``.

Each subcommand lives in the module that does the work and takes its own arguments there.
"""

import importlib
import sys

COMMANDS = {
    "doctor": ("q1course.doctor", "check that this machine can run the course"),
    "follow": ("q1course.replay", "run one closed-loop episode, write its video and plot"),
    "exercises": (
        "q1course.exercises",
        "generate exercises/ from solutions/ (or --check they are fresh)",
    ),
    "data": ("q1course.data", "render a labelled data set (COCO) or rebuild the learned detector"),
    "grade": ("q1course.grading", "grade a folder of student submissions into a gradebook"),
    "detect-bag": (
        "q1course.bag_detections",
        "run the detector over a ROS 2 bag's images into a CSV and a bag",
    ),
    "ros2-package": (
        "q1course.ros2_package",
        "write the article's ROS 2 package q1_color_follower",
    ),
}


def _usage():
    lines = ["usage: q1course COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {name:10s} {help_text}" for name, (_, help_text) in COMMANDS.items()]
    lines.append("\nRun 'q1course COMMAND --help' for a command's arguments.")
    return "\n".join(lines)


def main(argv=None):
    """Run the command named by ``argv[0]`` and return its exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage(), file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"q1course: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    return module.main(rest)


if __name__ == "__main__":
    sys.exit(main())
