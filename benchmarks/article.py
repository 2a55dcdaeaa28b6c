"""The article's ``color_detector`` callback body, written plainly: the benchmarks' baseline.

Not a benchmark itself; ``bench_*.py`` import it (the script's folder is on ``sys.path``).
"""

import cv2
import numpy as np

KERNEL = np.ones((5, 5), np.uint8)


def detector(image, to_hsv=cv2.COLOR_BGR2HSV):
    """Centroid ``(cx, cy)`` as ints of the largest red blob, or None; no checks, as in the article.

    ``to_hsv`` is the colour conversion: BGR from ``cv_bridge`` (the article), or
    ``cv2.COLOR_RGB2HSV`` for MuJoCo's raw RGB frame (the bare loop skips the BGR copy).
    """
    hsv = cv2.cvtColor(image, to_hsv)
    mask1 = cv2.inRange(hsv, np.array([0, 100, 100]), np.array([10, 255, 255]))
    mask2 = cv2.inRange(hsv, np.array([160, 100, 100]), np.array([179, 255, 255]))
    mask = cv2.bitwise_or(mask1, mask2)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, KERNEL)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, KERNEL)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if contours:
        largest = max(contours, key=cv2.contourArea)
        moments = cv2.moments(largest)
        if moments["m00"] != 0:
            return int(moments["m10"] / moments["m00"]), int(moments["m01"] / moments["m00"])
    return None
