"""A learned ball detector: per-pixel colour features -> a small neural network, run with ONNX.

The article's detector asks one question of each pixel: is its hue, saturation and value inside a
hand-tuned box? This one asks a classifier trained on labelled synthetic frames
(:mod:`q1course.data`), and gives it what a box cannot use: the pixel's colour relative to the
whole image's (so a warm or dim light shifts both), in several colour spaces, and next to its
neighbourhood's. The classifier (scikit-learn's ``MLPClassifier``) is exported to ONNX with
skl2onnx and run with onnxruntime, the inference runtime the article names; the model file ships
in ``q1course/assets/learned/`` and ``q1course data train`` rebuilds it from its seed. A second
stage knows what colour cannot: the ball is a sphere, so of the blobs only a ball-shaped one is
reported (:func:`plausible_ball`). :func:`data_loop` is the article's data loop at small scale.

:func:`load_detector` gives a detector with the article's contract: ``find_target(bgr) -> Target
| None`` (also its ``__call__``, so ``loop.follow(world, detector=...)`` takes it) and
``mask(bgr)``. :func:`evaluate` scores any such detector on labelled frames.
"""

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from q1course import ASSETS, _checks, vision
from q1course._checks import bgr_image
from q1course._checks import mask as mask_of

MODEL_PATH = ASSETS / "learned" / "ball_mlp.onnx"
"""The shipped model (built by ``q1course data train`` with :data:`TRAINING`)."""

TRAINING = {
    "n": 600,
    "seed": 0,
    "chance": 0.5,
    "hidden": (32,),
    "samples_per_frame": 500,
    "max_iter": 60,
}
"""How the shipped model was built: frames rendered, seed, the chance each randomised factor is on
in a frame (:func:`q1course.randomize.draw`), layer sizes, pixels sampled per frame, epochs."""

WORK_WIDTH = 240
"""Frames are classified at this width (height in proportion): 7x fewer pixels than 640x480."""

FEATURES = (
    "b",
    "g",
    "r",
    "b_rel",
    "g_rel",
    "r_rel",
    "b_str",
    "g_str",
    "r_str",
    "chroma_g",
    "chroma_r",
    "hue_cos",
    "hue_sin",
    "sat",
    "val",
    "red_minus_local",
)
"""The per-pixel features, in the order :func:`features` returns them."""

_MIN_AREA = 30.0  # blob area in pixels at 640x480 below which nothing is reported (scaled by size)
_THRESHOLD = 0.5  # ball probability at which a pixel counts as ball
_MAX_ASPECT = 1.05  # the widest blob, over its height, that can be the ball (1: a disc)
_MAX_FILL = 0.85  # the most of its bounding box the ball's blob fills (a cut disc: 0.843)
_MAX_TOP = 0.7  # how much of its width a ball's top 5 % of rows may span (a disc's: 0.44)


def _work_size(shape):
    h, w = shape[:2]
    if w <= WORK_WIDTH:
        return w, h
    return WORK_WIDTH, max(1, round(h * WORK_WIDTH / w))


def features(bgr):
    """Per-pixel features of a frame at the working resolution.

    Parameters
    ----------
    bgr : ndarray, (H, W, 3) uint8
        Camera image in BGR order.

    Returns
    -------
    ndarray, (h * w, len(FEATURES)) float32
        One row per pixel of the frame resized to :data:`WORK_WIDTH` (row-major).
    """
    bgr = bgr_image("bgr", bgr)
    size = _work_size(bgr.shape)
    small = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA) if size != bgr.shape[1::-1] else bgr
    img = small.astype(np.float32) * np.float32(1 / 255)
    # Relative to the whole image: a coloured or dim light scales every pixel's channels alike, so
    # dividing by the image's mean colour (grey world) undoes most of it. Stretching each channel
    # between its dark and bright ends (of a thumbnail, cheap) undoes haze's added grey.
    thumb = cv2.resize(img, (32, 24), interpolation=cv2.INTER_AREA).reshape(-1, 3)
    low, high = thumb.min(axis=0), thumb.max(axis=0)
    rel = img * (1 / 3 / (thumb.mean(axis=0) + 1e-3))
    stretched = (img - low) * (1 / (high - low + 1e-3))
    chroma = img[:, :, 1:] / (img.sum(axis=2, keepdims=True) + 1e-3)  # brightness removed
    hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV_FULL)  # 8-bit: hue 0..255 for the full circle
    hue = hsv[:, :, 0].astype(np.float32) * np.float32(2 * np.pi / 256)
    sat = hsv[:, :, 1].astype(np.float32) * np.float32(1 / 255)
    # Local contrast: how much redder a pixel is than its 9x9 neighbourhood.
    red_excess = rel[:, :, 2] - 0.5 * (rel[:, :, 0] + rel[:, :, 1])
    columns = (
        img,
        rel,
        stretched,
        chroma[:, :, :1],
        chroma[:, :, 1:],
        (np.cos(hue) * sat)[:, :, None],
        (np.sin(hue) * sat)[:, :, None],
        sat[:, :, None],
        img.max(axis=2, keepdims=True),
        (red_excess - cv2.blur(red_excess, (9, 9)))[:, :, None],
    )
    return np.concatenate(columns, axis=2).reshape(-1, len(FEATURES))


def _session(model_bytes, threads=1):
    import onnxruntime as ort

    options = ort.SessionOptions()
    # A fixed thread count: the same speed in every run, and the other core left to rendering.
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.log_severity_level = 3  # errors only: nothing on stderr in notebooks
    return ort.InferenceSession(model_bytes, options, providers=["CPUExecutionProvider"])


class LearnedDetector:
    """The learned detector: ONNX per-pixel classifier, the article's clean-up, a shape check.

    Parameters
    ----------
    model : bytes or path
        The ONNX model (bytes, or a file path).
    threads : int
        onnxruntime's intra-op threads (1 keeps the other core free; 2 is faster alone).
    shape_check : bool
        Report only blobs shaped like the ball (:func:`plausible_ball`); ``False`` for the
        largest blob whatever its shape, as the article does.
    """

    def __init__(self, model=MODEL_PATH, threads=1, shape_check=True):
        if isinstance(model, (str, Path)):
            path = Path(model)
            if not path.exists():
                raise FileNotFoundError(
                    f"model: no ONNX file at {path}; build it with 'python -m q1course data train'"
                )
            model = path.read_bytes()
        if not isinstance(model, bytes):
            raise TypeError(f"model must be ONNX bytes or a file path, got {type(model).__name__}")
        threads = _checks.integer("threads", threads, minimum=1)
        self.shape_check = _checks.instance_of("shape_check", shape_check, bool, "True or False")
        self.model_bytes = model
        try:
            self._session = _session(model, threads)
        except Exception as error:  # onnxruntime's own error types are not importable up front
            raise ValueError(f"model: not a loadable ONNX model ({error})") from None
        (expected,) = self._session.get_inputs()
        if expected.shape[-1] != len(FEATURES):
            raise ValueError(
                f"model: takes {expected.shape[-1]} features per pixel, but learned.features "
                f"gives {len(FEATURES)}; rebuild it with 'python -m q1course data train'"
            )
        self._input = expected.name
        outputs = [o.name for o in self._session.get_outputs()]
        self._output = "probabilities" if "probabilities" in outputs else outputs[-1]

    def probability(self, bgr):
        """Ball probability per pixel at the working resolution, ``(h, w)`` float32 0..1."""
        bgr = bgr_image("bgr", bgr)
        w, h = _work_size(bgr.shape)
        (prob,) = self._session.run([self._output], {self._input: features(bgr)})
        return prob[:, 1].reshape(h, w)

    def _small_mask(self, bgr):
        small = (self.probability(bgr) > _THRESHOLD).astype(np.uint8) * 255
        return vision.clean_mask(small, 3)

    def mask(self, bgr):
        """Ball pixels, ``(H, W)`` uint8 of 0/255 at the frame's own size."""
        small = self._small_mask(bgr)
        if small.shape != bgr.shape[:2]:
            return cv2.resize(small, bgr.shape[1::-1], interpolation=cv2.INTER_NEAREST)
        return small

    def find_target(self, bgr):
        """The ball's centroid and area like :func:`q1course.vision.find_target`, or ``None``.

        The largest blob wins, as in the article, but with ``shape_check`` only among blobs
        shaped like the ball (:func:`plausible_ball`).
        """
        small = self._small_mask(bgr)
        scale = bgr.shape[1] / small.shape[1]
        min_area = _MIN_AREA * bgr.shape[0] * bgr.shape[1] / (640 * 480) / scale**2
        contours, _ = cv2.findContours(small, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        for contour in sorted(contours, key=cv2.contourArea, reverse=True):
            area = cv2.contourArea(contour)
            if area < min_area:
                break
            if self.shape_check and not plausible_ball(contour, small.shape):
                continue
            center = vision.centroid(contour)
            if center is None:
                continue
            # Pixel centres: x_small + 0.5 spans scale pixels of the full frame.
            x, y = ((c + 0.5) * scale - 0.5 for c in center)
            return vision.Target(x=float(x), y=float(y), area=float(area * scale**2))
        return None

    __call__ = find_target


def plausible_ball(contour, shape):
    """Could this blob be the ball's silhouette: a disc, perhaps cut by straight edges?

    A sphere images as a disc from any pose of the camera (tilted or not). Occluders stand on
    the floor and cut it with vertical edges, which take width and leave its height; the image's
    borders cut it too. So the ball's blob

    * is round on top: its top rows are narrow (a dome), unless the image's top cuts it (judged
      on blobs 16 px tall or more);
    * is never wider than tall, unless the image's top or bottom cuts it;
    * fills at most 0.843 of its bounding box (a disc cut once by a straight line; 0.785 uncut),
      judged only away from the image's borders, which may cut it more than once.

    Floors and walls seen through a colour threshold have a straight top edge or are wide;
    boxes fill their bounding box. Blobs under 8 px tall pass: their outline is too coarse.

    Parameters
    ----------
    contour : ndarray
        An outer contour as ``cv2.findContours`` returns it.
    shape : tuple
        The mask's ``(height, width)``, pixels.
    """
    _checks.instance_of("contour", contour, np.ndarray, "a contour from cv2.findContours")
    if contour.dtype != np.int32 or contour.size < 2 or contour.shape[-1] != 2:
        raise ValueError(
            f"contour must be int32 (x, y) points as cv2.findContours returns, got an array of "
            f"{contour.dtype} with shape {contour.shape}"
        )
    if not (isinstance(shape, tuple) and len(shape) >= 2):
        raise TypeError(f"shape must be the mask's (height, width), got {shape!r}")
    x, y, width, height = cv2.boundingRect(contour)
    if x == 0 and y == 0 and x + width >= shape[1] and y + height >= shape[0]:
        return False  # the whole image: a dark or blank frame, never something to steer at
    if height < 8:
        return True
    points = contour.reshape(-1, 2)
    top = points[points[:, 1] <= y + 0.05 * height, 0]
    if y > 0 and height >= 16 and top.max() - top.min() + 1 > _MAX_TOP * width:
        return False
    cut_across = y == 0 or y + height >= shape[0]  # by the image's top or bottom
    if not cut_across and width - 1 > _MAX_ASPECT * (height + 1):  # +-1: pixel outlines
        return False
    inside = not cut_across and x > 0 and x + width < shape[1]
    return not inside or cv2.contourArea(contour) <= _MAX_FILL * width * height


class ArticleDetector:
    """The article's detector (:func:`q1course.vision.find_target`) with a ``mask`` method."""

    def mask(self, bgr):
        """The article's cleaned HSV mask, ``(H, W)`` uint8 of 0/255."""
        return vision.clean_mask(vision.hsv_mask(bgr))

    def find_target(self, bgr):
        """:func:`q1course.vision.find_target` with the article's settings."""
        return vision.find_target(bgr)

    __call__ = find_target


def load_detector(path=MODEL_PATH, threads=1):
    """The shipped learned detector (or the ONNX model at ``path``): a :class:`LearnedDetector`."""
    return LearnedDetector(path, threads)


# --- training -----------------------------------------------------------------------------------
def training_pixels(frames, samples_per_frame=TRAINING["samples_per_frame"], seed=0):
    """Features and labels of pixels sampled from labelled frames, balanced for learning.

    Per frame: up to a third of ``samples_per_frame`` from the ball, a third from look-alike
    props, the rest from everywhere else, half of those (if there are) from pixels the article's
    HSV box wrongly calls red.

    Returns
    -------
    X : ndarray, (N, len(FEATURES)) float32
    y : ndarray, (N,) int64, 1 for ball
    """
    rng = np.random.default_rng([seed, 11])
    xs, ys = [], []
    for frame in frames:
        feats = features(frame.bgr)
        size = _work_size(frame.bgr.shape)
        ball = cv2.resize(frame.ball, size, interpolation=cv2.INTER_AREA).reshape(-1)
        props = np.zeros(size[::-1], np.uint8)
        for mask in frame.distractors.values():
            props |= cv2.resize(mask, size, interpolation=cv2.INTER_AREA)
        props = props.reshape(-1)
        is_ball, is_prop = ball >= 128, (props > 0) & (ball == 0)
        rest = (ball == 0) & ~is_prop
        picks = []
        for where, count in ((is_ball, samples_per_frame // 3), (is_prop, samples_per_frame // 3)):
            idx = np.flatnonzero(where)
            if idx.size:
                picks.append(rng.choice(idx, size=min(count, idx.size), replace=False))
        # The article's false positives are the hard negatives: half the rest come from them.
        article = cv2.resize(vision.hsv_mask(frame.bgr), size, interpolation=cv2.INTER_NEAREST)
        hard = rest & (article.reshape(-1) > 0)
        count = samples_per_frame - sum(p.size for p in picks)
        for where, k in ((hard, count // 2), (rest, count - min(count // 2, hard.sum()))):
            idx = np.flatnonzero(where)
            if idx.size:
                picks.append(rng.choice(idx, size=min(k, idx.size), replace=False))
        pick = np.concatenate(picks)
        xs.append(feats[pick])
        ys.append(is_ball[pick].astype(np.int64))
    return np.concatenate(xs), np.concatenate(ys)


def train(
    frames,
    seed=0,
    hidden=TRAINING["hidden"],
    samples_per_frame=TRAINING["samples_per_frame"],
    max_iter=TRAINING["max_iter"],
):
    """Train the per-pixel classifier on labelled frames and export it to ONNX.

    Parameters
    ----------
    frames : iterable of data.Frame
        Labelled frames (their ``ball`` and ``distractors`` masks are the labels).
    seed : int
        Seeds the pixel sampling and the network's initial weights: same frames and seed, same
        model.
    hidden : tuple of int
        Hidden layer sizes of the MLP.
    samples_per_frame : int
        Pixels sampled per frame.
    max_iter : int
        Training epochs (Adam).

    Returns
    -------
    bytes
        The ONNX model (load it with :class:`LearnedDetector`).
    """
    from skl2onnx import to_onnx

    X, y = training_pixels(frames, samples_per_frame, seed)
    model = _fit(X, y, seed, hidden, max_iter)
    clf = model[-1]
    onx = to_onnx(model, X[:1], options={id(clf): {"zipmap": False}}, target_opset=17)
    return onx.SerializeToString()


def _fit(X, y, seed, hidden, max_iter):
    """The scikit-learn pipeline (standardise, then MLP) fitted to features ``X``, labels ``y``."""
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.neural_network import MLPClassifier
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    if y.min() == y.max():
        raise ValueError("frames must contain both ball and non-ball pixels to train on")
    clf = MLPClassifier(
        hidden_layer_sizes=tuple(hidden),
        max_iter=max_iter,
        random_state=seed,
        early_stopping=False,
        alpha=1e-4,
        batch_size=512,
    )
    model = make_pipeline(StandardScaler(), clf)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # a fixed epoch budget, on purpose
        model.fit(X, y)
    return model


def build(data=None, n=None, seed=0, out=None, progress=False):
    """Rebuild the learned model: render (or read) the training frames, train, write the ONNX file.

    Parameters
    ----------
    data : path or None
        A data set folder from :func:`q1course.data.generate` (its train split is used), or
        ``None`` to render ``n`` frames with ``seed``.
    n : int or None
        Frames to render; default :data:`TRAINING`'s.
    seed : int
    out : path or None
        Where to write; default :data:`MODEL_PATH`.
    progress : bool
        A tqdm bar over the frames on stderr.

    Returns
    -------
    Path
        The file written.
    """
    from q1course import data as dataset

    if data is not None:
        frames = dataset.load(data, "train")
    else:
        n = TRAINING["n"] if n is None else n
        frames = dataset.frames(n, seed, splits="train", chance=TRAINING["chance"])
    if progress:
        from tqdm import tqdm

        total = len(frames) if data is not None else n
        frames = tqdm(frames, total=total, unit="frame", file=sys.stderr, desc="frames")
    start = time.perf_counter()
    model = train(list(frames), seed=seed)
    out = MODEL_PATH if out is None else Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_bytes(model)
    if progress:
        print(
            f"frames {'read' if data is not None else 'rendered'} and trained in "
            f"{time.perf_counter() - start:.1f} s, "
            f"{len(model) / 1e3:.0f} kB",
            file=sys.stderr,
        )
    return out


# --- evaluation ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Evaluation:
    """How a detector did on labelled frames.

    Attributes
    ----------
    n_visible, n_empty : int
        Frames with the ball visible (at least ``min_visible`` pixels) and with no ball pixel.
    hit_rate : float
        Fraction of visible-ball frames where the target was within ``tolerance`` px of the truth.
    false_alarm_rate : float
        Fraction of ball-free frames where a target was reported.
    precision, recall : float
        Per frame: hits / reports, hits / visible-ball frames.
    iou : float
        Mean intersection over union of mask and truth over visible-ball frames.
    median_error : float
        Median centroid error (px) over visible-ball frames where a target was reported.
    """

    n_visible: int
    n_empty: int
    hit_rate: float
    false_alarm_rate: float
    precision: float
    recall: float
    iou: float
    median_error: float


def iou(mask, truth):
    """Intersection over union of two binary masks (any non-zero is set); 1.0 if both are empty."""
    a, b = mask_of("mask", mask) > 0, mask_of("truth", truth) > 0
    if a.shape != b.shape:
        raise ValueError(f"mask and truth must have the same shape, got {a.shape} and {b.shape}")
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def evaluate(detector, frames, tolerance=8.0, min_visible=20):
    """Score ``detector`` (with ``mask`` and ``find_target``) on labelled frames.

    A frame with the ball visible (``min_visible`` pixels or more) is a hit when the reported
    centroid lies within ``tolerance`` pixels of the ball's true (visible) centroid; a frame with no
    ball pixel at all is a false alarm when anything is reported. Frames with a sliver of ball
    (1..min_visible-1 px) count for neither.
    """
    for method in ("find_target", "mask"):
        if not callable(getattr(detector, method, None)):
            raise TypeError(
                f"detector must have find_target(bgr) and mask(bgr) methods (a LearnedDetector or "
                f"ArticleDetector), got {type(detector).__name__} without {method}"
            )
    tolerance = _checks.real_number("tolerance", tolerance, minimum=0, strict=True)
    min_visible = _checks.integer("min_visible", min_visible, minimum=1)
    hits = reports = visible = empty = alarms = 0
    ious, errors = [], []
    for frame in frames:
        if not (hasattr(frame, "bgr") and hasattr(frame, "ball")):
            raise TypeError(f"frames must hold data.Frame objects, got a {type(frame).__name__}")
        target = detector.find_target(frame.bgr)
        area, truth = frame.ball_area, frame.ball_centroid
        if area == 0:
            empty += 1
            alarms += target is not None
            reports += target is not None
        elif area >= min_visible:
            visible += 1
            reports += target is not None
            ious.append(iou(detector.mask(frame.bgr), frame.ball))
            if target is not None:
                error = float(np.hypot(target.x - truth[0], target.y - truth[1]))
                errors.append(error)
                hits += error <= tolerance
    return Evaluation(
        n_visible=visible,
        n_empty=empty,
        hit_rate=hits / visible if visible else float("nan"),
        false_alarm_rate=alarms / empty if empty else float("nan"),
        precision=hits / reports if reports else float("nan"),
        recall=hits / visible if visible else float("nan"),
        iou=float(np.mean(ious)) if ious else float("nan"),
        median_error=float(np.median(errors)) if errors else float("nan"),
    )


# --- the data loop ------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopRound:
    """One round of :func:`data_loop`: how the model of that round did in its episodes.

    Attributes
    ----------
    round : int
        0 is the starting model; round ``k`` uses the model retrained after ``k`` rounds.
    frames : int
        Camera frames seen in the round's measuring episodes (the same worlds every round).
    failures : int
        Of them, frames where the detector was wrong (a miss, a centroid more than 8 px off, or
        a report without a ball in view).
    training_frames : int
        Size of the training set the round's model was trained on.
    """

    round: int
    frames: int
    failures: int
    training_frames: int

    @property
    def failure_rate(self):
        """Failures per frame seen."""
        return self.failures / self.frames if self.frames else float("nan")


class _Recorder:
    """A detector for ``loop.follow`` that also keeps the frames it got wrong (with their truth)."""

    def __init__(self, labeller, detector, conditions, tolerance=8.0, min_visible=20):
        self.labeller, self.detector, self.conditions = labeller, detector, conditions
        self.tolerance, self.min_visible = tolerance, min_visible
        self.failures, self.frames = [], 0

    def __call__(self, bgr):
        from q1course import data

        seen = self.conditions.camera(bgr)
        target = self.detector.find_target(seen)
        # The world is still at the frame's instant: the labels are the frame's, props included.
        ball, props = self.labeller.masks()
        frame = data.Frame(seen, ball, props, self.conditions, "train", self.frames)
        self.frames += 1
        area = frame.ball_area
        if area == 0:
            wrong = target is not None
        elif area >= self.min_visible:
            x, y = frame.ball_centroid
            wrong = target is None or math.hypot(target.x - x, target.y - y) > self.tolerance
        else:
            wrong = False  # a sliver at the edge: no verdict
        if wrong:
            self.failures.append(frame)
        return target


def data_loop(
    frames,
    rounds=2,
    episodes=4,
    seed=0,
    duration=6.0,
    camera_hz=10.0,
    per_episode=4,
    width=320,
    height=240,
    chance=TRAINING["chance"],
    **training,
):
    """The article's data loop at small scale: deploy, record the failures, retrain, repeat.

    Each round measures the current model in ``episodes`` closed-loop episodes (``loop.follow``
    with the article's controller) in fixed randomised worlds, the same every round and never
    trained on. Then it deploys the model in ``episodes`` fresh randomised worlds, keeps the
    camera frames where it was wrong against the simulator's ground truth, adds up to
    ``per_episode`` of each episode's (evenly spread: a robot that lost the ball stands still and
    sees the same frame again and again) to the training set and retrains with the same seed.

    Parameters
    ----------
    frames : list of data.Frame
        The starting training set.
    rounds : int
        Retraining rounds (the history has ``rounds + 1`` entries, the first the starting model).
    episodes : int
        Episodes per round, both to measure and to collect failures.
    seed : int
        Seeds the worlds (the measuring ones, and fresh ones to learn from every round) and the
        training.
    duration, camera_hz : float
        Length (simulated seconds) and camera rate (Hz) of each episode.
    per_episode : int
        Most failure frames added from one episode.
    width, height : int
        The episodes' camera size in pixels.
    chance : float
        How often each randomised factor is on in a world (:func:`q1course.randomize.draw`).
    **training
        Passed to :func:`train` (``hidden``, ``samples_per_frame``, ``max_iter``).

    Returns
    -------
    model : bytes
        The last round's ONNX model.
    history : list of LoopRound
    """
    from q1course import data, loop, randomize, sim

    training_set = list(frames)
    model = train(training_set, seed=seed, **training)
    history = []
    with sim.World(seed=0, width=width, height=height) as world:
        labeller = data.Labeller(world)

        def run(detector, key, episode):
            # One closed-loop episode in the randomised world drawn from (seed, key, episode).
            rng = np.random.default_rng([seed, key, episode])
            world.reset(int(rng.integers(2**31)))
            conditions = randomize.randomize(world, rng, split="train", chance=chance)
            recorder = _Recorder(labeller, detector, conditions)
            loop.follow(world, detector=recorder, duration=duration, camera_hz=camera_hz)
            return recorder

        for round_ in range(rounds + 1):
            detector = LearnedDetector(model)
            # Measured in the same worlds every round, never trained on: rounds compare fairly.
            checks = [run(detector, 0, e) for e in range(episodes)]
            history.append(
                LoopRound(
                    round_,
                    sum(r.frames for r in checks),
                    sum(len(r.failures) for r in checks),
                    len(training_set),
                )
            )
            if round_ == rounds:
                break
            # Deployed in fresh worlds; what it gets wrong there joins the training set.
            for e in range(episodes):
                failures = run(detector, round_ + 1, e).failures
                step = max(1, math.ceil(len(failures) / per_episode))
                training_set += failures[::step][:per_episode]
            model = train(training_set, seed=seed, **training)
        labeller.close()
    return model, history
