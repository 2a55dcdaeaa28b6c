"""Interactive notebook controls: HSV threshold sliders over camera frames (lesson 5).

:func:`hsv_explorer` puts the article's two red hue bands, saturation and value on sliders and
redraws the article's mask as they move, over one frame or a choice of scenes: tune the box for
one light, then switch the light. The article's pipeline does the work (``vision.hsv_mask``,
``vision.clean_mask``, ``vision.find_target``); this module only wires it to ipywidgets.

A widget needs a live kernel. Executed headless (nbval, nbconvert) or exported to HTML without
widget state, the same output shows a still PNG of the starting thresholds instead, and its text
is a short fixed description, so strict nbval reproduces it.
"""

import base64

import cv2
import ipywidgets
import numpy as np

from q1course import _checks, learned, vision, viz

_SLIDER = {"style": {"description_width": "110px"}, "layout": {"width": "460px"}}


class HSVExplorer:
    """Sliders for the article's HSV box over labelled frames, with the mask redrawn live.

    Build it with :func:`hsv_explorer`. The picture shows the frame with the detector's target
    (left) and the cleaned mask over the darkened frame (right): green where the mask covers the
    ball, red where it marks something else, blue where it misses the ball (frames without a ball
    label show the mask in green).

    Attributes
    ----------
    hue_bands : tuple of two ipywidgets.IntRangeSlider
        Hue bounds of the two bands (OpenCV units, 0..179; red wraps, so it needs both ends).
    saturation, value : ipywidgets.IntRangeSlider
        Saturation and value bounds (0..255), shared by both bands as in the article.
    scene : ipywidgets.Dropdown
        Which frame is shown (one entry per key of ``frames``).
    image : ipywidgets.Image
        The picture (PNG) for the current thresholds and scene.
    readout : ipywidgets.Label
        What the detector made of it: mask size, IoU with the ball, target and its error.
    """

    def __init__(self, frames, ranges, crop):
        self._frames, self._crop = frames, crop
        low, high = ranges
        self.hue_bands = tuple(
            ipywidgets.IntRangeSlider(
                value=(box.lower[0], box.upper[0]), min=0, max=179, description=name, **_SLIDER
            )
            for name, box in (("hue, band 1", low), ("hue, band 2", high))
        )
        self.saturation, self.value = (
            ipywidgets.IntRangeSlider(
                value=(low.lower[i], low.upper[i]), min=0, max=255, description=name, **_SLIDER
            )
            for i, name in ((1, "saturation"), (2, "value"))
        )
        self.scene = ipywidgets.Dropdown(options=list(frames), description="scene", **_SLIDER)
        self.image = ipywidgets.Image(format="png")
        self.readout = ipywidgets.Label()
        controls = (self.scene, *self.hue_bands, self.saturation, self.value)
        for control in controls:
            control.observe(self._redraw, names="value")
        shown = controls if len(frames) > 1 else controls[1:]
        self.box = ipywidgets.VBox([*shown, self.image, self.readout])
        self._redraw()

    @property
    def ranges(self):
        """The sliders' thresholds as ``vision.find_target`` takes them (like ``vision.RED``)."""
        (s_low, s_high), (v_low, v_high) = self.saturation.value, self.value.value
        return tuple(
            vision.HSVRange((h_low, s_low, v_low), (h_high, s_high, v_high))
            for h_low, h_high in (band.value for band in self.hue_bands)
        )

    @property
    def mask(self):
        """The article's cleaned mask of the current frame at the sliders' thresholds, 0/255."""
        return vision.clean_mask(vision.hsv_mask(self._frames[self.scene.value][0], self.ranges))

    def _redraw(self, change=None):
        bgr, truth = self._frames[self.scene.value]
        mask, ranges = self.mask, self.ranges
        target = vision.find_target(bgr, ranges)
        overlay = viz.mask_overlay(bgr, mask, mask if truth is None else truth)
        crop = self._crop or (slice(None), slice(None))
        picture = np.hstack([vision.draw_target(bgr, target)[crop], overlay[crop]])
        self.image.value = cv2.imencode(".png", picture)[1].tobytes()
        self.readout.value = self._describe(mask, truth, target)

    def _describe(self, mask, truth, target):
        text = f"{self.scene.value}: mask {np.count_nonzero(mask)} px"
        if truth is not None:
            text += f", IoU with the ball {learned.iou(mask, truth):.2f}"
        if target is None:
            return text + "; no target"
        text += f"; target ({target.x:.0f}, {target.y:.0f})"
        if truth is not None and truth.any():
            rows, cols = np.nonzero(truth)
            error = np.hypot(target.x - cols.mean(), target.y - rows.mean())
            text += f", {error:.1f} px from the ball's centre"
        return text

    def __repr__(self):
        # Fixed and short: strict nbval compares this text, so no pixels and no model ids.
        bands = " or ".join(f"{lo}-{hi}" for lo, hi in (band.value for band in self.hue_bands))
        (s_low, s_high), (v_low, v_high) = self.saturation.value, self.value.value
        scenes = f"{len(self._frames)} scene{'s' if len(self._frames) > 1 else ''}"
        return (
            f"HSV explorer, {scenes}: hue {bands}, S {s_low}-{s_high}, "
            f"V {v_low}-{v_high} (run the notebook to move the sliders)"
        )

    def _repr_mimebundle_(self, include=None, exclude=None):
        # One output, three forms: a live frontend shows the widget; nbconvert's HTML without
        # widget state shows the PNG (the start thresholds); nbval and terminals read the text.
        bundle = self.box._repr_mimebundle_(include=include, exclude=exclude)
        bundle["text/plain"] = repr(self)
        bundle["image/png"] = base64.b64encode(self.image.value).decode("ascii")
        return bundle


def hsv_explorer(frames, ranges=vision.RED, crop=None):
    """Sliders for the article's HSV thresholds over camera frames; display it in a notebook.

    Parameters
    ----------
    frames : dict of str -> Frame or ndarray, or one of them
        The scenes to choose from: labelled ``q1course.data.Frame`` objects (their ``.bgr`` and,
        for the error colours, ``.ball``) or BGR uint8 images (H, W, 3).
    ranges : pair of (lower, upper)
        Starting thresholds: two hue bands sharing their saturation and value bounds, in
        OpenCV units (hue 0..179); default the article's :data:`q1course.vision.RED`.
    crop : tuple of two slices, optional
        ``(rows, cols)`` of the frame to show, e.g. ``(slice(150, 330), slice(160, 480))``; the
        detector still sees the whole frame.

    Returns
    -------
    HSVExplorer
        Shown by the notebook when it ends a cell; its sliders are attributes for scripts.
    """
    crop = _check_crop(crop)
    return HSVExplorer(_check_frames(frames, crop), _check_bands(ranges), crop)


def _check_frames(frames, crop):
    if not isinstance(frames, dict):
        if not isinstance(getattr(frames, "bgr", frames), np.ndarray):
            raise TypeError(
                "frames must be a dict of name -> frame, or one frame (a data.Frame or a BGR "
                f"image), got {type(frames).__name__}"
            )
        frames = {"frame": frames}
    if not frames:
        raise ValueError("frames must hold at least one frame, got an empty dict")
    checked = {}
    for name, frame in frames.items():
        bgr = _checks.bgr_image(f"frames[{name!r}]", getattr(frame, "bgr", frame))
        truth = getattr(frame, "ball", None)
        if truth is not None:
            truth = _checks.mask(f"frames[{name!r}].ball", truth)
            if truth.shape != bgr.shape[:2]:
                raise ValueError(
                    f"frames[{name!r}].ball must have the image's height and width "
                    f"{bgr.shape[:2]}, got {truth.shape}"
                )
        if crop is not None and bgr[crop].size == 0:
            raise ValueError(f"crop {crop!r} leaves nothing of frames[{name!r}] ({bgr.shape})")
        checked[str(name)] = (bgr, truth)
    return checked


def _check_bands(ranges):
    boxes = vision._check_ranges(ranges)
    shared = {box.lower[1:] + box.upper[1:] for box in boxes}
    if len(boxes) != 2 or len(shared) != 1:
        raise ValueError(
            "ranges must be two hue bands with the same saturation and value bounds, like "
            f"vision.RED, got {ranges!r}"
        )
    return boxes


def _check_crop(crop):
    if crop is not None:
        _checks.instance_of("crop", crop, tuple, "a (rows, cols) tuple of slices")
        if len(crop) != 2 or not all(isinstance(part, slice) for part in crop):
            raise ValueError(f"crop must be (rows, cols), two slices, got {crop!r}")
    return crop
