"""Figures and tables for the lessons: image grids, the hue wheel, mask overlays, the loop diagram.

Every function draws with matplotlib at a modest resolution (``DPI``) so executed notebooks stay
small, and returns the figure; end a notebook cell with ``plt.show()`` to display it.
"""

import math

import cv2
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch, Wedge

from q1course import vision

DPI = 80
"""Resolution of the lesson figures, dots per inch."""


def to_rgb(image):
    """A BGR uint8 image (or a 2-D mask) as RGB for matplotlib; masks become grey images."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image must be a numpy array, got {type(image).__name__}")
    if image.ndim == 2:
        image = (image != 0).astype(np.uint8) * 255 if image.dtype == np.bool_ else image
        return np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim == 3 and image.shape[2] == 3:
        return image[:, :, ::-1]
    raise ValueError(f"image must be (H, W) or (H, W, 3) BGR, got shape {image.shape}")


def show_images(images, titles=None, columns=3, width=10.0, crop=None):
    """A grid of BGR images and masks with titles.

    Parameters
    ----------
    images : sequence of ndarray
        BGR uint8 images (H, W, 3) or masks (H, W).
    titles : sequence of str, optional
    columns : int
        Images per row.
    width : float
        Figure width in inches (the height follows from the images' aspect ratio).
    crop : tuple of slices, optional
        ``(rows, cols)`` applied to every image, e.g. ``(slice(180, 330), slice(240, 400))``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    images = list(images)
    if not images:
        raise ValueError("images must hold at least one image, got none")
    titles = list(titles) if titles is not None else [""] * len(images)
    if len(titles) != len(images):
        raise ValueError(f"titles must have one entry per image ({len(images)}), got {len(titles)}")
    if crop is not None:
        images = [image[crop] for image in images]
    columns = max(1, min(int(columns), len(images)))
    rows = math.ceil(len(images) / columns)
    height, image_width = images[0].shape[:2]
    cell = width / columns
    figure, axes = plt.subplots(
        rows,
        columns,
        figsize=(width, rows * (cell * height / image_width + 0.35)),
        dpi=DPI,
        squeeze=False,
    )
    for axis in axes.flat:
        axis.axis("off")
    for axis, image, title in zip(axes.flat, images, titles):
        axis.imshow(to_rgb(image), interpolation="nearest")
        axis.set_title(title, fontsize=10)
    figure.tight_layout(pad=0.3)
    return figure


def hue_wheel(ranges=vision.RED, saturation=255, value=255):
    """OpenCV's hue circle (0..179) with the hues that ``ranges`` accept marked.

    Only the hue bounds of ``ranges`` are drawn (at full saturation and value by default).

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, (wheel, strip) = plt.subplots(
        1, 2, figsize=(10, 3.6), dpi=DPI, gridspec_kw={"width_ratios": [1, 1.6]}
    )
    hues = np.arange(180)
    hsv = np.array([[[h, saturation, value] for h in hues]], np.uint8)
    colours = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0] / 255
    accepted = np.zeros(180, bool)
    for lower, upper in ranges:
        accepted[int(lower[0]) : int(upper[0]) + 1] = True
    for (
        h
    ) in hues:  # OpenCV hue h is 2h degrees; counter-clockwise from the right, like a colour wheel
        wheel.add_patch(Wedge((0, 0), 1.0, 2 * h, 2 * h + 2, width=0.35, color=colours[h]))
        if accepted[h]:
            wheel.add_patch(Wedge((0, 0), 1.12, 2 * h, 2 * h + 2, width=0.1, color="black"))
    for h in (0, 10, 30, 60, 90, 120, 150, 160):
        angle = math.radians(2 * h)
        wheel.text(
            1.27 * math.cos(angle),
            1.27 * math.sin(angle),
            str(h),
            ha="center",
            va="center",
            fontsize=9,
        )
    wheel.text(0, 0, "OpenCV hue\n0..179\n(x2 = degrees)", ha="center", va="center", fontsize=9)
    wheel.set_xlim(-1.45, 1.45)
    wheel.set_ylim(-1.45, 1.45)
    wheel.set_aspect("equal")
    wheel.axis("off")
    wheel.set_title("black arc: hues inside the ranges", fontsize=10)
    strip.imshow(colours[None, :, :].repeat(12, axis=0), aspect="auto", extent=(-0.5, 179.5, 0, 1))
    strip.fill_between(hues, 1.0, 1.25, where=accepted, step="mid", color="black")
    strip.set_ylim(0, 1.3)
    strip.set_yticks([])
    strip.set_xticks([0, 10, 30, 60, 90, 120, 150, 160, 179])
    strip.set_xlabel("hue (OpenCV units)")
    strip.set_title("the same hues unrolled: red sits at both ends", fontsize=10)
    figure.tight_layout()
    return figure


def mask_overlay(bgr, predicted, truth):
    """The image with the mask's errors coloured: green correct, red false alarm, blue missed.

    Parameters
    ----------
    bgr : ndarray, (H, W, 3) uint8
    predicted, truth : ndarray, (H, W)
        Binary masks (non-zero = marked).

    Returns
    -------
    ndarray, (H, W, 3) uint8 BGR
        The image darkened, with true positives green, false positives red, false negatives blue.
    """
    predicted, truth = np.asarray(predicted) != 0, np.asarray(truth) != 0
    if predicted.shape != truth.shape or bgr.shape[:2] != truth.shape:
        raise ValueError(
            f"bgr, predicted and truth must have the same height and width, got "
            f"{bgr.shape[:2]}, {predicted.shape}, {truth.shape}"
        )
    canvas = (bgr // 2).astype(np.uint8)
    canvas[predicted & truth] = (0, 200, 0)
    canvas[predicted & ~truth] = (0, 0, 255)
    canvas[~predicted & truth] = (255, 80, 0)
    return canvas


_STAGES = (  # (label, what it is here, article's ROS piece, (x, y))
    ("Perception", "vision.find_target\nimage -> Target", "color_detector", (0.0, 1.0)),
    ("Decision", "controller.PController\nTarget -> Twist", "simple_controller", (1.0, 0.0)),
    ("Action", "wheel speeds\n(differential drive)", "/cmd_vel -> motors", (0.0, -1.0)),
    ("World", "sim.World (MuJoCo)\nrobot, ball, camera", "Gazebo", (-1.0, 0.0)),
)
_LINKS = (
    "Target (x, y, area)\n/target_position",
    "Twist\n/cmd_vel",
    "robot moves,\nthe view changes",
    "BGR image\n/camera/image_raw",
)


def loop_diagram():
    """The closed loop the course builds: perception -> decision -> action -> world -> perception.

    Returns
    -------
    matplotlib.figure.Figure
    """
    figure, axis = plt.subplots(figsize=(8, 6), dpi=DPI)
    centres = [np.array(stage[3]) * np.array([2.3, 1.6]) for stage in _STAGES]
    for (label, what, ros, _), centre in zip(_STAGES, centres):
        axis.add_patch(
            FancyBboxPatch(
                centre - (0.95, 0.42),
                1.9,
                0.84,
                boxstyle="round,pad=0.05",
                facecolor="#e8f0fa",
                edgecolor="#2c5d8f",
                linewidth=1.5,
            )
        )
        axis.text(*(centre + (0, 0.2)), label, ha="center", va="center", fontsize=13, weight="bold")
        axis.text(
            *(centre - (0, 0.12)), what, ha="center", va="center", fontsize=9, family="monospace"
        )
        axis.text(
            *(centre - (0, 0.58)),
            f"article: {ros}",
            ha="center",
            va="center",
            fontsize=8,
            color="#555",
        )
    for index, text in enumerate(_LINKS):
        start, end = centres[index], centres[(index + 1) % len(centres)]
        direction = (end - start) / np.linalg.norm(end - start)
        offset = direction * np.array([0.9, 0.6]) * 1.1
        axis.add_patch(
            FancyArrowPatch(
                start + offset,
                end - offset,
                arrowstyle="-|>",
                mutation_scale=18,
                connectionstyle="arc3,rad=-0.25",
                color="#2c5d8f",
                linewidth=1.8,
            )
        )
        middle = (start + end) / 2
        axis.text(*(middle * 1.42), text, ha="center", va="center", fontsize=8.5, color="#1d3f61")
    axis.text(
        0,
        0,
        "the loop runs\nevery camera frame\n(latency matters)",
        ha="center",
        va="center",
        fontsize=9,
        style="italic",
        color="#555",
    )
    axis.set_xlim(-3.6, 3.6)
    axis.set_ylim(-2.5, 2.5)
    axis.set_aspect("equal")
    axis.axis("off")
    figure.tight_layout(pad=0.2)
    return figure


def _format(value, spec):
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        text = format(value, spec)
        return format(0.0, spec) if float(text) == 0 else text  # no "-0.0"
    return str(value)


def print_table(rows, columns=None, float_format=".2f"):
    """Print ``rows`` (a list of dicts) as an aligned text table; NaN prints as ``-``.

    Parameters
    ----------
    rows : list of dict
    columns : list of str, optional
        Which keys to print, in order (default: the first row's keys). A ``"\n"`` in a key
        splits its header over lines, which keeps columns narrow.
    float_format : str or dict
        Format spec for floats, or a dict of spec per column (others use ``".2f"``).
    """
    rows = list(rows)
    if not rows:
        print("(no rows)")
        return
    columns = list(columns or rows[0])
    missing = [column for column in columns if any(column not in row for row in rows)]
    if missing:
        raise ValueError(f"columns must be keys of every row; missing: {missing}")
    specs = float_format if isinstance(float_format, dict) else {}
    default = ".2f" if isinstance(float_format, dict) else float_format
    cells = [
        [_format(row[column], specs.get(column, default)) for column in columns] for row in rows
    ]
    headers = [column.split("\n") for column in columns]
    depth = max(len(lines) for lines in headers)
    headers = [[""] * (depth - len(lines)) + lines for lines in headers]  # bottom-aligned
    widths = [
        max(*(len(line) for line in header), *(len(line[i]) for line in cells))
        for i, header in enumerate(headers)
    ]
    aligned = [str.ljust if isinstance(rows[0][column], str) else str.rjust for column in columns]
    for level in range(depth):
        print(
            "  ".join(
                align(header[level], width)
                for header, width, align in zip(headers, widths, aligned)
            )
        )
    print("  ".join("-" * width for width in widths))
    for line in cells:
        print("  ".join(align(cell, width) for cell, width, align in zip(line, widths, aligned)))
