"""Synthetic camera images drawn from small JSON specs (hidden cases and self-checks alike).

A spec describes an image, not an answer: background, shapes (circles, rectangles, ellipses)
in BGR colours, seeded specks (noise the detector's *open* removes, holes its *close* fills)
and seeded sensor noise. The same spec always draws the same pixels (cv2 drawing and numpy's
seeded generator are deterministic), so expected answers can be computed from q1course's
reference implementation whenever they are needed instead of being stored.
"""

import cv2
import numpy as np


def _bgr(value):
    if len(value) != 3:
        raise ValueError(f"a colour must be 3 BGR values 0..255, got {value!r}")
    return tuple(int(v) for v in value)


def draw(spec):
    """The BGR uint8 image a scene spec describes.

    Parameters
    ----------
    spec : dict
        ``size`` [height, width] in pixels; ``background`` a BGR triple or
        ``{"gradient": [top_bgr, bottom_bgr]}``; optional ``shapes`` (each with one of
        ``circle`` [cx, cy, r], ``rect`` [x0, y0, x1, y1], ``ellipse`` [cx, cy, ax, ay, angle_deg],
        and ``bgr``), ``specks`` (each ``count``, ``radius``, ``bgr``, ``seed``, optional
        ``region`` [x0, y0, x1, y1]) and ``noise`` (``sigma`` in grey levels, ``seed``).

    Returns
    -------
    ndarray, (height, width, 3) uint8
    """
    height, width = (int(v) for v in spec["size"])
    background = spec.get("background", [0, 0, 0])
    if isinstance(background, dict):
        top, bottom = (np.array(_bgr(c), float) for c in background["gradient"])
        ramp = np.linspace(0.0, 1.0, height)[:, None, None]
        image = (
            np.broadcast_to(top + (bottom - top) * ramp, (height, width, 3))
            .round()
            .astype(np.uint8)
            .copy()
        )
    else:
        image = np.full((height, width, 3), _bgr(background), np.uint8)
    for shape in spec.get("shapes", []):
        colour = _bgr(shape["bgr"])
        if "circle" in shape:
            cx, cy, r = shape["circle"]
            cv2.circle(image, (int(cx), int(cy)), int(r), colour, -1, cv2.LINE_8)
        elif "rect" in shape:
            x0, y0, x1, y1 = (int(v) for v in shape["rect"])
            cv2.rectangle(image, (x0, y0), (x1, y1), colour, -1)
        elif "ellipse" in shape:
            cx, cy, ax, ay, angle = shape["ellipse"]
            cv2.ellipse(
                image, (int(cx), int(cy)), (int(ax), int(ay)), float(angle), 0, 360, colour, -1
            )
        else:
            raise ValueError(f"unknown shape {shape!r}")
    for specks in spec.get("specks", []):
        rng = np.random.default_rng(int(specks["seed"]))
        x0, y0, x1, y1 = specks.get("region", [0, 0, width - 1, height - 1])
        xs = rng.integers(x0, x1 + 1, int(specks["count"]))
        ys = rng.integers(y0, y1 + 1, int(specks["count"]))
        for x, y in zip(xs, ys):
            cv2.circle(image, (int(x), int(y)), int(specks["radius"]), _bgr(specks["bgr"]), -1)
    noise = spec.get("noise")
    if noise:
        rng = np.random.default_rng(int(noise["seed"]))
        jitter = rng.normal(0.0, float(noise["sigma"]), image.shape)
        image = np.clip(image + jitter, 0, 255).round().astype(np.uint8)
    return image


def mask_of(image, bgr):
    """Where ``image`` has exactly colour ``bgr``: 255/0 uint8 (a helper for self-checks)."""
    return np.where(np.all(image == np.array(_bgr(bgr), np.uint8), axis=2), 255, 0).astype(np.uint8)


def random_mask(spec):
    """A seeded 0/255 uint8 mask: ``size`` [h, w], ``density`` in [0, 1], ``blur`` (odd px or 0), ``seed``."""
    height, width = (int(v) for v in spec["size"])
    rng = np.random.default_rng(int(spec["seed"]))
    field = rng.random((height, width))
    if spec.get("blur"):
        k = int(spec["blur"])
        field = cv2.GaussianBlur(field, (k, k), 0)
        # Re-rank so that ``density`` stays the fraction of set pixels after blurring.
        field = np.argsort(np.argsort(field, axis=None)).reshape(field.shape) / field.size
    return np.where(field < float(spec["density"]), 255, 0).astype(np.uint8)
