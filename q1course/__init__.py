"""Q1 Vision-Control Lab: the camera-to-motor loop of a small robot, one module per stage.

    sim.World --BGR image--> vision.find_target --Target | None--> controller.PController
        --Twist--> kinematics.wheel_speeds --wheel speeds--> sim.World

``loop.follow`` runs it frame by frame and records an ``Episode``.
``analysis`` holds the linear models of this loop (python-control). Import the stage you need,
e.g. ``from q1course import vision``; only ``sim`` and what uses it load MuJoCo.
"""

from pathlib import Path

__version__ = "0.1.0"

ASSETS = Path(__file__).resolve().parent / "assets"
"""What q1course needs at run time, installed with it: ``models/`` (MuJoCo), ``images/`` (test
images and their ground truth), ``config/``. The repository's top-level ``assets/`` holds only
what the repository needs (the tool that renders the images, JupyterLab's settings)."""
