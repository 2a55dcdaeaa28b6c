"""A labelled synthetic data set: randomised camera frames with exact per-pixel labels, as COCO.

Every rendered pixel comes with its label from MuJoCo's segmentation rendering (which object it
shows), so :func:`frames` yields images with exact ball and distractor masks and the conditions
drawn (:mod:`q1course.randomize`). :func:`generate` writes them as a data set annotation tools
read (CVAT, Label Studio import COCO)::

    out_dir/images/000000.png ...
    out_dir/annotations/train.json, val.json, test.json   (COCO instance segmentation, RLE)

Each COCO image entry also carries its ``split``, ``conditions`` and the ball's true centroid and
visible area; tools ignore those keys. Splits are fixed by the seed, and the test split holds
conditions training never sees (:data:`q1course.randomize.HELD_OUT`). :func:`load` reads a split
back (with pycocotools). ``q1course data generate|train`` is the command line.
"""

import argparse
import json
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from q1course import _checks, randomize

CATEGORIES = (
    {"id": 1, "name": "ball", "supercategory": "target"},
    {"id": 2, "name": "distractor", "supercategory": "look-alike"},
)
"""COCO categories: the red ball and the look-alike props."""

SPLITS = {"train": 0.7, "val": 0.15, "test": 0.15}
"""Fractions of the frames in each split (the test split draws the held-out conditions)."""

_DISTRACTOR_GEOMS = tuple(randomize.DISTRACTOR_COLOURS)


@dataclass
class Frame:
    """One labelled camera frame.

    Attributes
    ----------
    bgr : ndarray, (H, W, 3) uint8
        What the camera saw (BGR), camera effects included.
    ball : ndarray, (H, W) uint8
        255 on the ball's visible pixels, 0 elsewhere (from segmentation rendering).
    distractors : dict of str -> ndarray (H, W) uint8
        Each look-alike prop's visible pixels (only those in view).
    conditions : randomize.Conditions
        What was drawn for this scene.
    split : str
        ``"train"``, ``"val"`` or ``"test"``.
    index : int
        The frame's number in its data set.
    """

    bgr: np.ndarray
    ball: np.ndarray
    distractors: dict
    conditions: randomize.Conditions
    split: str
    index: int

    @property
    def ball_area(self):
        """The ball's visible area in pixels."""
        return int(np.count_nonzero(self.ball))

    @property
    def ball_contrast(self):
        """How much the ball stands out, 8-bit levels: the distance between the mean BGR colours
        of its visible pixels and of a ring 7 px wide around them; 0.0 without a ball in view."""
        ball = self.ball > 0
        ring = cv2.dilate(self.ball, np.ones((15, 15), np.uint8)) > 0
        ring &= ~ball
        if not ball.any() or not ring.any():
            return 0.0
        pixels = self.bgr.astype(np.float64)
        return float(np.linalg.norm(pixels[ball].mean(axis=0) - pixels[ring].mean(axis=0)))

    @property
    def ball_centroid(self):
        """The ball's true centroid ``(x, y)`` in pixels (of its visible pixels), or ``None``."""
        ys, xs = np.nonzero(self.ball)
        return (float(xs.mean()), float(ys.mean())) if xs.size else None


def _splits(n, seed):
    order = np.random.default_rng([seed, 3]).permutation(n)
    train_end = round(SPLITS["train"] * n)
    val_end = train_end + round(SPLITS["val"] * n)
    names = np.empty(n, object)
    names[order[:train_end]], names[order[train_end:val_end]], names[order[val_end:]] = (
        "train",
        "val",
        "test",
    )
    return names


class Labeller:
    """Exact labels of what the robot camera sees now, from MuJoCo's segmentation rendering.

    ``masks()`` gives the ball's mask and each look-alike prop's in view (uint8 0/255, the
    camera's size); ``close()`` frees the renderer.
    """

    def __init__(self, world):
        import mujoco  # loaded already by the world, with the right OpenGL backend

        self._mujoco, self._world = mujoco, world
        self._renderer = mujoco.Renderer(world.model, world.height, world.width)
        self._renderer.enable_segmentation_rendering()
        self._geoms = {name: world.model.geom(name).id for name in _DISTRACTOR_GEOMS}

    def masks(self):
        r, w = self._renderer, self._world
        r.update_scene(w.data, camera="q1_camera")
        ids = r.render()
        geom = ids[:, :, 1] == int(self._mujoco.mjtObj.mjOBJ_GEOM)
        ball = ((ids[:, :, 0] == w.ball_geom_id) & geom).astype(np.uint8) * 255
        props = {}
        for name, gid in self._geoms.items():
            hit = (ids[:, :, 0] == gid) & geom
            if hit.any():
                props[name] = hit.astype(np.uint8) * 255
        return ball, props

    def close(self):
        self._renderer.close()


def frames(
    n,
    seed=0,
    factors=randomize.FACTORS,
    width=640,
    height=480,
    absent_fraction=0.2,
    splits=None,
    chance=1.0,
):
    """Render ``n`` randomised, labelled frames (a generator of :class:`Frame`).

    Parameters
    ----------
    n : int
        Number of frames.
    seed : int
        Fixes everything: robot poses, conditions, splits.
    factors : sequence of str
        Which of :data:`q1course.randomize.FACTORS` to randomise.
    width, height : int
        Image size in pixels.
    absent_fraction : float
        Fraction of frames (drawn at random) with the ball out of view, 0..1.
    splits : str or None
        ``None`` splits the frames by :data:`SPLITS` (fixed by ``seed``); a split name gives every
        frame that split (``"test"`` draws the held-out conditions).
    chance : float
        Probability that each factor is on in a scene (:func:`q1course.randomize.draw`).
    """
    n = _checks.integer("n", n, minimum=1)
    seed = _checks.integer("seed", seed)
    absent_fraction = _checks.real_number("absent_fraction", absent_fraction, minimum=0, maximum=1)
    _checks.one_of("splits", splits, (None, *SPLITS))
    chance = _checks.real_number("chance", chance, minimum=0.0, maximum=1.0)
    randomize.draw(np.random.default_rng(0), factors, chance=chance)  # checks the factors now
    names = _splits(n, seed) if splits is None else [splits] * n
    return _rendered(n, seed, factors, width, height, absent_fraction, names, chance)


def _rendered(n, seed, factors, width, height, absent_fraction, names, chance):
    """The generator behind :func:`frames`, whose arguments are checked before it starts."""
    from q1course import sim

    with sim.World(seed=0, width=width, height=height) as world:
        labeller = Labeller(world)
        try:
            for i in range(n):
                rng = np.random.default_rng([seed, i])
                world.reset(int(rng.integers(2**31)))
                split = "test" if names[i] == "test" else "train"
                present = rng.random() >= absent_fraction
                conditions = randomize.randomize(world, rng, factors, split, present, chance)
                bgr = conditions.camera(world.render())
                ball, props = labeller.masks()
                yield Frame(bgr, ball, props, conditions, str(names[i]), i)
        finally:
            labeller.close()


def _rle(mask):
    from pycocotools import mask as coco_mask

    rle = coco_mask.encode(np.asfortranarray(mask > 0, dtype=np.uint8))
    area = float(coco_mask.area(rle))
    bbox = [float(v) for v in coco_mask.toBbox(rle)]
    rle["counts"] = rle["counts"].decode("ascii")
    return rle, area, bbox


def generate(
    n,
    seed,
    out_dir,
    factors=randomize.FACTORS,
    width=640,
    height=480,
    absent_fraction=0.2,
    progress=False,
    chance=1.0,
):
    """Write ``n`` labelled frames to ``out_dir`` as PNG images and COCO JSON, one file per split.

    Parameters are those of :func:`frames`; ``progress`` shows a tqdm bar on stderr (for the
    command line). Returns the paths of the annotation files, by split.
    """
    _checks.integer("n", n, minimum=1)
    chance = _checks.real_number("chance", chance, minimum=0.0, maximum=1.0)
    out_dir = Path(out_dir)
    (out_dir / "images").mkdir(parents=True, exist_ok=True)
    (out_dir / "annotations").mkdir(exist_ok=True)
    coco = {
        name: {
            "info": {
                "description": "Q1 course synthetic red-ball frames",
                "seed": int(seed),
                "factors": list(factors),
                "chance": float(chance),
            },
            "images": [],
            "annotations": [],
            "categories": list(CATEGORIES),
        }
        for name in SPLITS
    }
    stream = frames(n, seed, factors, width, height, absent_fraction, chance=chance)
    if progress:
        from tqdm import tqdm

        stream = tqdm(stream, total=n, unit="frame", file=sys.stderr)
    annotation_id = 0
    for frame in stream:
        file_name = f"images/{frame.index:06d}.png"
        cv2.imwrite(str(out_dir / file_name), frame.bgr)
        entry = coco[frame.split]
        entry["images"].append(
            {
                "id": frame.index,
                "file_name": file_name,
                "width": width,
                "height": height,
                "split": frame.split,
                "conditions": frame.conditions.to_dict(),
                "ball_area": frame.ball_area,
                "ball_centroid": frame.ball_centroid,
            }
        )
        instances = [(1, frame.ball)] if frame.ball_area else []
        instances += [(2, mask) for mask in frame.distractors.values()]
        for category, mask in instances:
            rle, area, bbox = _rle(mask)
            annotation_id += 1
            entry["annotations"].append(
                {
                    "id": annotation_id,
                    "image_id": frame.index,
                    "category_id": category,
                    "segmentation": rle,
                    "area": area,
                    "bbox": bbox,
                    "iscrowd": 0,
                }
            )
    paths = {}
    for name, content in coco.items():
        paths[name] = out_dir / "annotations" / f"{name}.json"
        paths[name].write_text(json.dumps(content))
    return paths


def load(out_dir, split):
    """Read one split of a data set :func:`generate` wrote, as a list of :class:`Frame`.

    Masks are decoded from the COCO RLE with pycocotools; ``conditions`` come back as
    :class:`~q1course.randomize.Conditions`.
    """
    from pycocotools import mask as coco_mask

    if split not in SPLITS:
        raise ValueError(f"split must be one of {tuple(SPLITS)}, got {split!r}")
    path = Path(out_dir) / "annotations" / f"{split}.json"
    if not path.exists():
        raise FileNotFoundError(f"no {split} annotations at {path}: run data.generate first")
    coco = json.loads(path.read_text())
    by_image = {}
    for ann in coco["annotations"]:
        by_image.setdefault(ann["image_id"], []).append(ann)
    result = []
    for image in coco["images"]:
        bgr = cv2.imread(str(Path(out_dir) / image["file_name"]), cv2.IMREAD_COLOR)
        ball = np.zeros((image["height"], image["width"]), np.uint8)
        distractors = {}
        for k, ann in enumerate(by_image.get(image["id"], [])):
            rle = dict(ann["segmentation"], counts=ann["segmentation"]["counts"].encode("ascii"))
            with warnings.catch_warnings():
                # pycocotools 2.0.11 under numpy 2 warns about __array__'s copy keyword, harmlessly
                warnings.simplefilter("ignore", DeprecationWarning)
                mask = coco_mask.decode(rle).astype(np.uint8) * 255
            if ann["category_id"] == 1:
                ball = mask
            else:
                distractors[f"distractor_{k}"] = mask
        c = dict(image["conditions"])
        c["ball_rgb"], c["distractors"] = tuple(c["ball_rgb"]), tuple(c["distractors"])
        result.append(
            Frame(bgr, ball, distractors, randomize.Conditions(**c), image["split"], image["id"])
        )
    return result


# --- the command line ---------------------------------------------------------------------------
def main(argv=None):
    """``q1course data generate|train``: write a data set, or (re)build the shipped model."""
    parser = argparse.ArgumentParser(prog="q1course data", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="render a labelled data set (PNG + COCO JSON)")
    gen.add_argument("out_dir", type=Path)
    gen.add_argument("-n", type=int, default=500, help="number of frames (default 500)")
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--width", type=int, default=640)
    gen.add_argument("--height", type=int, default=480)
    gen.add_argument(
        "--factors",
        nargs="+",
        default=list(randomize.FACTORS),
        choices=randomize.FACTORS,
        help="factors to randomise (default all)",
    )
    gen.add_argument(
        "--chance",
        type=float,
        default=1.0,
        help="probability each factor is on in a scene (default 1: all at once; the shipped "
        "model trained on 0.5)",
    )
    train = sub.add_parser("train", help="train the learned detector and export it to ONNX")
    train.add_argument(
        "--data",
        type=Path,
        default=None,
        help="a data set folder (its train split); default: render frames",
    )
    train.add_argument(
        "-n",
        type=int,
        default=None,
        help="frames to render when --data is not given (default: the shipped model's)",
    )
    train.add_argument("--seed", type=int, default=0)
    train.add_argument(
        "--out", type=Path, default=None, help="ONNX file to write (default: the packaged model)"
    )
    args = parser.parse_args(argv)
    try:
        return _run(args)
    except (TypeError, ValueError, FileNotFoundError) as error:
        parser.error(str(error))  # the message and the usage, exit status 2; no traceback


def _run(args):
    if args.command == "generate":
        paths = generate(
            args.n,
            args.seed,
            args.out_dir,
            tuple(args.factors),
            args.width,
            args.height,
            progress=True,
            chance=args.chance,
        )
        for name, path in paths.items():
            print(f"{name}: {path}")
        return 0
    from q1course import learned

    path = learned.build(data=args.data, n=args.n, seed=args.seed, out=args.out, progress=True)
    print(f"wrote {path}")
    return 0
