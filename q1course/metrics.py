"""How good is a detector? Masks and centroids scored against the simulator's ground truth.

``mask_scores`` compares a predicted binary mask with the true one (precision, recall, IoU);
``segmentation_table`` and ``centroid_table`` run the article's detector over the course's test
images (:mod:`q1course.images`) and return one row per image, ready for
:func:`q1course.viz.print_table`.
"""

import math
from dataclasses import dataclass

import numpy as np

from q1course import camera, images, vision


@dataclass(frozen=True)
class MaskScores:
    """Agreement of a predicted mask with the true one, counted in pixels.

    Attributes
    ----------
    precision : float
        Of the pixels marked, the fraction that are truly the object: TP / (TP + FP).
        NaN when nothing is marked.
    recall : float
        Of the object's pixels, the fraction marked: TP / (TP + FN). NaN when there is no object.
    iou : float
        Intersection over union: TP / (TP + FP + FN). NaN when both masks are empty.
    true_positives, false_positives, false_negatives : int
        Pixel counts.
    """

    precision: float
    recall: float
    iou: float
    true_positives: int
    false_positives: int
    false_negatives: int


def _as_bool_mask(mask, name):
    if not isinstance(mask, np.ndarray):
        raise TypeError(f"{name} must be a numpy array (H, W), got {type(mask).__name__}")
    if mask.ndim != 2 or mask.size == 0:
        raise ValueError(f"{name} must be a non-empty 2-D mask (H, W), got shape {mask.shape}")
    return mask != 0


def _ratio(numerator, denominator):
    return numerator / denominator if denominator else math.nan


def mask_scores(predicted, truth):
    """Precision, recall and IoU of ``predicted`` against ``truth``.

    Parameters
    ----------
    predicted, truth : ndarray, (H, W)
        Binary masks of the same shape; any non-zero pixel counts as marked (0/255 or bool).

    Returns
    -------
    MaskScores
    """
    predicted, truth = _as_bool_mask(predicted, "predicted"), _as_bool_mask(truth, "truth")
    if predicted.shape != truth.shape:
        raise ValueError(f"predicted and truth must have the same shape, got {predicted.shape} and {truth.shape}")
    tp = int(np.count_nonzero(predicted & truth))
    fp = int(np.count_nonzero(predicted & ~truth))
    fn = int(np.count_nonzero(~predicted & truth))
    return MaskScores(precision=_ratio(tp, tp + fp), recall=_ratio(tp, tp + fn), iou=_ratio(tp, tp + fp + fn),
                      true_positives=tp, false_positives=fp, false_negatives=fn)


def segmentation_table(ranges=vision.RED, kernel_size=5, names=None):
    """Score the cleaned colour mask on every test image.

    Parameters
    ----------
    ranges : sequence of (lower, upper)
        HSV boxes (default the article's :data:`~q1course.vision.RED`).
    kernel_size : int
        Open/close kernel side in pixels (odd).
    names : list of str, optional
        Test images to score (default all, see :func:`q1course.images.names`).

    Returns
    -------
    list of dict
        Per image: ``image``, ``lighting``, ``marked_px`` (pixels the mask marks), ``ball_px``
        (true visible ball pixels), ``precision``, ``recall``, ``iou``.
    """
    rows = []
    for name in names or images.names():
        mask = vision.clean_mask(vision.hsv_mask(images.load(name), ranges), kernel_size)
        scores = mask_scores(mask, images.load_mask(name))
        rows.append({"image": name, "lighting": images.ground_truth(name).lighting,
                     "marked_px": scores.true_positives + scores.false_positives,
                     "ball_px": scores.true_positives + scores.false_negatives,
                     "precision": scores.precision, "recall": scores.recall, "iou": scores.iou})
    return rows


def centroid_table(ranges=vision.RED, kernel_size=5, min_area=0.0, names=None):
    """Run :func:`~q1course.vision.find_target` on every test image and compare with the truth.

    Returns
    -------
    list of dict
        Per image: ``image``; ``true_x``, ``true_y`` (visible-pixel centroid, pixels; NaN when the
        ball is not visible); ``found_x``, ``found_y`` (detector's centroid, NaN when it found
        nothing); ``error_px`` (distance between the two); ``true_bearing_deg`` (the ball
        centre's true angle, degrees, positive left) and ``bearing_deg`` (from the detected column
        with :func:`~q1course.camera.bearing`).
    """
    rows = []
    for name in names or images.names():
        truth = images.ground_truth(name)
        target = vision.find_target(images.load(name), ranges, kernel_size, min_area)
        true_x = math.nan if truth.centroid_x is None else truth.centroid_x
        true_y = math.nan if truth.centroid_y is None else truth.centroid_y
        found_x, found_y = (math.nan, math.nan) if target is None else (target.x, target.y)
        rows.append({"image": name, "true_x": true_x, "true_y": true_y, "found_x": found_x, "found_y": found_y,
                     "error_px": math.hypot(found_x - true_x, found_y - true_y),
                     "true_bearing_deg": math.degrees(truth.bearing_rad),
                     "bearing_deg": math.degrees(camera.bearing(found_x)) if target else math.nan})
    return rows
