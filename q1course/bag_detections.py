"""The course's detector over any ROS 2 bag: ``q1course detect-bag BAG``.

:func:`detect_bag` reads the images of a ROS 2 bag — one a student records on a real Q1 with
``ros2 bag record /camera/image_raw`` (sqlite3, Humble's default storage, or MCAP; ``Image``
in bgr8 / rgb8 or ``CompressedImage`` in jpeg / png) — through :mod:`q1course.rosbag`, runs a
detector and controller on each (default the article's), and writes the results as a CSV
(:data:`CSV_COLUMNS`) and as a new MCAP bag with ``/target_position`` and ``/cmd_vel``.
"""

import argparse
import csv
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from q1course import vision
from q1course._checks import detection
from q1course.camera import Q1_CAMERA, Intrinsics
from q1course.controller import article_controller
from q1course.rosbag import (
    IMAGE_TOPIC,
    TOPICS,
    BagError,
    _BagWriter,
    _point,
    _twist,
    read_images,
    read_messages,
)

CSV_COLUMNS = ("stamp_ns", "x", "y", "area", "linear_x", "angular_z")
"""Columns of :func:`detect_bag`'s CSV: image stamp (ns), target (pixels, empty when nothing was
found), command (m/s, rad/s)."""


def _camera_intrinsics(bag, image_topic, width, height):
    """The bag's own ``camera_info`` beside ``image_topic`` (its K), or ``None``."""
    info_topic = image_topic.rsplit("/", 1)[0] + "/camera_info"
    try:
        for _, info in read_messages(bag, info_topic, ("sensor_msgs/msg/CameraInfo",)):
            k = np.asarray(info.k, dtype=float)
            if k[0] > 0 and (int(info.width), int(info.height)) == (width, height):
                return Intrinsics(
                    fx=float(k[0]),
                    fy=float(k[4]),
                    cx=float(k[2]),
                    cy=float(k[5]),
                    width=width,
                    height=height,
                )
            return None
    except BagError:
        return None
    return None


# --- bag -> detections -------------------------------------------------------------------------
@dataclass(frozen=True)
class BagDetections:
    """What :func:`detect_bag` did.

    Attributes
    ----------
    csv, bag : Path
        The CSV written (:data:`CSV_COLUMNS`) and the new bag (``/target_position``, ``/cmd_vel``).
    topic : str
        The image topic read.
    frames, found : int
        Images read, and images in which the detector found a target.
    intrinsics : Intrinsics
        The camera model the controller's gain was scaled for: the bag's ``camera_info`` when it
        has one, else the Q1's lens at the images' size.
    seconds : float
        Wall-clock seconds for reading, detecting and writing (machine-dependent).
    """

    csv: Path
    bag: Path
    topic: str
    frames: int
    found: int
    intrinsics: Intrinsics
    seconds: float


def _outputs(bag, out):
    bag = Path(bag)
    if out is None:
        stem = bag.name[: -len(bag.suffix)] if bag.is_file() and bag.suffix else bag.name
        out = bag.parent / f"{stem}_detections.csv"
    out = Path(out)
    if out.suffix.lower() != ".csv":
        raise ValueError(f"out must name a .csv file, got {str(out)!r}")
    if not out.parent.is_dir():
        raise FileNotFoundError(f"out's folder {str(out.parent)!r} does not exist")
    new_bag = out.with_suffix("")
    if new_bag.exists():
        raise FileExistsError(
            f"the output bag {str(new_bag)!r} already exists: remove it or choose another out"
        )
    return out, new_bag


def detect_bag(bag, topic=IMAGE_TOPIC, out=None, *, detector=vision.find_target, controller=None):
    """Run a detector and a controller over every image of a ROS 2 bag; write a CSV and a bag.

    Parameters
    ----------
    bag : str or Path
        A rosbag2 folder (sqlite3 or MCAP storage) or its .db3 / .mcap file.
    topic : str
        The image topic, ``sensor_msgs/msg/Image`` (bgr8, rgb8) or ``CompressedImage``
        (jpeg, png); default ``/camera/image_raw``.
    out : str, Path or None
        The CSV to write (:data:`CSV_COLUMNS`); the new bag is the same path without ``.csv``.
        Default ``<bag>_detections.csv`` next to the bag.
    detector : callable
        ``bgr -> Target | None``; default the article's :func:`q1course.vision.find_target`
        (any detector with that signature works, a learned one too).
    controller : callable or None
        ``Target | None -> Twist``; default :func:`~q1course.controller.article_controller`
        for the bag's camera (its ``camera_info`` beside the image topic, else the Q1's lens).

    Returns
    -------
    BagDetections
    """
    if not callable(detector):
        raise TypeError(f"detector must be callable bgr -> Target | None, got {detector!r}")
    if controller is not None and not callable(controller):
        raise TypeError(f"controller must be callable Target | None -> Twist, got {controller!r}")
    out, new_bag = _outputs(bag, out)
    start = time.perf_counter()
    frames = found = 0
    intrinsics = None
    writer = None
    try:
        with out.open("w", newline="") as handle:
            table = csv.writer(handle)
            table.writerow(CSV_COLUMNS)
            for stamp, log_ns, image in read_images(bag, topic):
                if writer is None:
                    height, width = image.shape[:2]
                    intrinsics = _camera_intrinsics(bag, topic, width, height) or Q1_CAMERA.scaled(
                        width, height
                    )
                    if controller is None:
                        controller = article_controller(intrinsics)
                    writer = _BagWriter(
                        new_bag,
                        {
                            "/target_position": TOPICS["/target_position"],
                            "/cmd_vel": TOPICS["/cmd_vel"],
                        },
                    )
                target = detection(detector(image))
                command = controller(target)
                v, w = float(command.linear_x), float(command.angular_z)
                if target is None:
                    table.writerow((stamp, "", "", "", repr(v), repr(w)))
                else:
                    found += 1
                    area = float(getattr(target, "area", math.nan))
                    table.writerow(
                        (
                            stamp,
                            repr(float(target.x)),
                            repr(float(target.y)),
                            "" if math.isnan(area) else repr(area),
                            repr(v),
                            repr(w),
                        )
                    )
                    writer.write("/target_position", log_ns, _point(stamp, target.x, target.y))
                writer.write("/cmd_vel", log_ns, _twist(v, w))
                frames += 1
        if writer is None:
            raise BagError(f"topic {topic!r} in bag {str(bag)!r} has no messages")
        writer.close()
    except BaseException:
        if writer is not None:
            writer.abort()
        out.unlink(missing_ok=True)
        raise
    return BagDetections(
        csv=out,
        bag=new_bag,
        topic=topic,
        frames=frames,
        found=found,
        intrinsics=intrinsics,
        seconds=time.perf_counter() - start,
    )


# --- command line ------------------------------------------------------------------------------
def main(argv=None):
    """``q1course detect-bag BAG [--topic T] [--out FILE]``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="q1course detect-bag",
        description="Run the article's colour detector and P controller over the images of a "
        "ROS 2 bag (sqlite3 or MCAP; Image bgr8/rgb8 or CompressedImage jpeg/png); "
        "write the targets and commands as a CSV and as a new MCAP bag.",
    )
    parser.add_argument("bag", help="rosbag2 folder, or its .db3 / .mcap file")
    parser.add_argument("--topic", default=IMAGE_TOPIC, help=f"image topic (default {IMAGE_TOPIC})")
    parser.add_argument(
        "--out",
        default=None,
        help="CSV to write; the new bag is the same path without .csv "
        "(default BAG_detections.csv next to the bag)",
    )
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        result = detect_bag(args.bag, topic=args.topic, out=args.out)
    except (BagError, OSError, ValueError) as err:
        print(f"q1course detect-bag: error: {err}", file=sys.stderr)
        return 1
    print(f"{result.frames} images on {result.topic}, target found in {result.found}")
    print(f"csv: {result.csv}\nbag: {result.bag}")
    print(f"{result.frames / max(result.seconds, 1e-9):.0f} images/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
