"""Self-checks of exercise 05 (robustness and data), on public cases only (see selfcheck.py)."""

import cv2
import numpy as np

from .selfcheck import _run


def _squares():
    a, b = np.zeros((20, 30), np.uint8), np.zeros((20, 30), np.uint8)
    a[2:8, 2:8], b[5:11, 5:11] = 255, 255  # 36 + 36 px overlapping in 9: IoU 9 / 63
    return a, b


def check_iou(iou):
    """Self-check for ``iou(mask, truth) -> float``."""
    a, b = _squares()
    _run(
        "iou of two overlapping squares",
        "(20, 30) masks: 6x6 squares overlapping in 3x3",
        iou,
        (a, b),
        [
            ("a number", lambda v: isinstance(v, (int, float, np.floating))),
            ("9 / 63 = 0.142857 within 1e-6", lambda v: abs(v - 9 / 63) < 1e-6),
        ],
    )
    _run(
        "iou of a mask with itself",
        "the first square twice",
        iou,
        (a, a),
        [("1.0", lambda v: abs(v - 1) < 1e-9)],
    )
    empty = np.zeros((20, 30), np.uint8)
    _run(
        "iou of two empty masks",
        "(20, 30) zeros twice",
        iou,
        (empty, empty),
        [("1.0 (nothing to find, nothing found: perfect)", lambda v: abs(v - 1) < 1e-9)],
    )


def check_score_frame(score_frame):
    """Self-check for ``score_frame(target, truth) -> str``."""
    truth = np.zeros((40, 50), np.uint8)
    cv2.circle(truth, (20, 15), 5, 255, -1)  # centroid (20, 15)
    none = np.zeros((40, 50), np.uint8)
    for given, args, expected in [
        ("target (22, 16), ball centred at (20, 15)", ((22.0, 16.0), truth), "hit"),
        ("target (20, 25): 10 px below the ball", ((20.0, 25.0), truth), "miss"),
        ("no target, ball visible", (None, truth), "miss"),
        ("target (5, 5), no ball in the frame", ((5.0, 5.0), none), "false alarm"),
        ("no target, no ball", (None, none), "correct rejection"),
    ]:
        _run(
            f"score_frame: {given}",
            given,
            score_frame,
            args,
            [(repr(expected), lambda v, e=expected: v == e)],
        )


def check_best_threshold(best_threshold):
    """Self-check for ``best_threshold(probability, truth, candidates) -> candidate``."""
    truth = np.zeros((30, 40), np.uint8)
    truth[10:20, 10:20] = 255
    probability = np.full((30, 40), 0.1, np.float32)
    probability[8:22, 8:22] = 0.45  # a halo around the square
    probability[10:20, 10:20] = 0.8  # the square itself
    _run(
        "best_threshold on a square with a halo",
        "(30, 40) probabilities: 0.8 square, 0.45 halo, 0.1 rest; candidates [0.05, 0.3, 0.5, 0.9]",
        best_threshold,
        (probability, truth, [0.05, 0.3, 0.5, 0.9]),
        [
            ("one of the candidates", lambda v: v in (0.05, 0.3, 0.5, 0.9)),
            ("0.5: above the halo, below the square (IoU 1)", lambda v: v == 0.5),
        ],
    )
