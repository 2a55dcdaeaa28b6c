"""How good is a detector? Masks and centroids scored against the simulator's ground truth.

``mask_scores`` compares a predicted binary mask with the true one (precision, recall, IoU);
``segmentation_table`` and ``centroid_table`` run the article's detector over the course's test
images (:mod:`q1course.images`) and return one row per image, ready for
:func:`q1course.viz.print_table`.
"""

import math
from dataclasses import dataclass

import cv2
import numpy as np

from q1course import _checks, camera, images, vision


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


def _ratio(numerator, denominator):
    return numerator / denominator if denominator else math.nan


def mask_scores(predicted, truth):
    """Precision, recall and IoU of ``predicted`` against ``truth``.

    Parameters
    ----------
    predicted, truth : ndarray, (H, W) uint8 or bool
        Binary masks of the same shape; any non-zero pixel counts as marked.

    Returns
    -------
    MaskScores
    """
    predicted = _checks.mask("predicted", predicted) != 0
    truth = _checks.mask("truth", truth) != 0
    if predicted.shape != truth.shape:
        raise ValueError(
            f"predicted and truth must have the same shape, got {predicted.shape} and {truth.shape}"
        )
    tp = int(np.count_nonzero(predicted & truth))
    fp = int(np.count_nonzero(predicted & ~truth))
    fn = int(np.count_nonzero(~predicted & truth))
    return MaskScores(
        precision=_ratio(tp, tp + fp),
        recall=_ratio(tp, tp + fn),
        iou=_ratio(tp, tp + fp + fn),
        true_positives=tp,
        false_positives=fp,
        false_negatives=fn,
    )


def add_sensor_noise(bgr, sigma, seed=0, correlation_px=0.0):
    """``bgr`` plus seeded Gaussian noise of standard deviation ``sigma`` grey levels per channel.

    Parameters
    ----------
    bgr : ndarray, (H, W, 3) uint8
    sigma : float
        Standard deviation of the noise in grey levels (0..255 scale), >= 0.
    seed : int
        Seed of the noise, >= 0: the same call gives the same image.
    correlation_px : float
        Standard deviation in pixels of the Gaussian blur applied to the noise field, >= 0
        (0: independent pixels); the blurred noise is rescaled to ``sigma``.

    Returns
    -------
    ndarray, (H, W, 3) uint8
        A new image, rounded to the nearest grey level and clipped to 0..255; ``sigma == 0``
        returns a copy.
    """
    bgr = _checks.bgr_image("bgr", bgr)
    sigma = _checks.real_number("sigma", sigma, minimum=0)
    correlation_px = _checks.real_number("correlation_px", correlation_px, minimum=0)
    seed = _checks.integer("seed", seed, minimum=0)
    if sigma == 0:
        return bgr.copy()
    noise = np.random.default_rng(seed).normal(0.0, 1.0, bgr.shape)
    if correlation_px > 0:
        noise = cv2.GaussianBlur(noise, (0, 0), correlation_px)
        noise /= noise.std()
    # Round, not truncate: astype alone would floor every value, a -0.5 grey-level bias.
    return np.clip(np.rint(bgr + sigma * noise), 0, 255).astype(np.uint8)


def segmentation_table(
    ranges=vision.RED, kernel_size=5, names=None, noise=0.0, seed=0, correlation_px=0.0
):
    """Score the cleaned colour mask on every test image.

    Parameters
    ----------
    ranges : sequence of (lower, upper)
        HSV boxes (default the article's :data:`~q1course.vision.RED`).
    kernel_size : int
        Open/close kernel side in pixels (odd).
    names : list of str, optional
        Test images to score (default all, see :func:`q1course.images.names`).
    noise, seed, correlation_px : float, int, float
        Sensor noise added first (:func:`add_sensor_noise`): standard deviation in grey levels,
        seed, and correlation length in pixels; ``noise=0`` (default) scores the clean renders.

    Returns
    -------
    list of dict
        Per image: ``image``, ``lighting``, ``raw_px`` (pixels the colour threshold marks before
        cleaning), ``marked_px`` (pixels the mask marks), ``ball_px``
        (true visible ball pixels), ``precision``, ``recall``, ``iou``.
    """
    rows = []
    for name in names or images.names():
        raw = vision.hsv_mask(
            add_sensor_noise(images.load(name), noise, seed, correlation_px), ranges
        )
        scores = mask_scores(vision.clean_mask(raw, kernel_size), images.load_mask(name))
        rows.append(
            {
                "image": name,
                "lighting": images.ground_truth(name).lighting,
                "raw_px": int(np.count_nonzero(raw)),
                "marked_px": scores.true_positives + scores.false_positives,
                "ball_px": scores.true_positives + scores.false_negatives,
                "precision": scores.precision,
                "recall": scores.recall,
                "iou": scores.iou,
            }
        )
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
        rows.append(
            {
                "image": name,
                "true_x": true_x,
                "true_y": true_y,
                "found_x": found_x,
                "found_y": found_y,
                "error_px": math.hypot(found_x - true_x, found_y - true_y),
                "true_bearing_deg": math.degrees(truth.bearing_rad),
                "bearing_deg": math.degrees(camera.bearing(found_x)) if target else math.nan,
            }
        )
    return rows
