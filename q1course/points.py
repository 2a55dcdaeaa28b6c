"""Depth to points to objects: the article's point-cloud segmentation, with Open3D as it uses.

The pipeline, one function per step::

    depth (H, W) --camera.backproject--> points (N, 3) --downsample (voxel grid)--> fewer points
      --remove_floor (RANSAC plane)--> objects --cluster (DBSCAN, eps 0.05 m, 10 points)--> labels

:func:`segment` runs it on one frame and returns a :class:`Segmentation`; :func:`find_ball_3d`
adds the colour camera (which cluster is red: :func:`pick_ball_cluster`) and fits the ball's
centre (:func:`fit_sphere`), giving a :class:`Ball3D` in metres. Points are in the camera's
optical frame (x right, y down, z forward); ``camera.Q1_BASE_FROM_CAMERA`` takes them onto the
robot. Open3D is made quiet at import (errors only) and its RANSAC is seeded on every call, so
results repeat exactly.
"""

import math
import os
from dataclasses import dataclass

import numpy as np

# Imported in Jupyter, Open3D prints a banner and starts its web viewer (output that breaks
# strict nbval, and a viewer the course does not use) unless this is set first.
os.environ.setdefault("OPEN3D_DISABLE_WEB_VISUALIZER", "true")
import open3d as o3d  # noqa: E402

from q1course import camera, vision
from q1course._checks import real_number

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
# segment_plane runs its RANSAC trials on parallel threads, so a seed alone does not make it repeat
# (about 1 call in 30 found another plane); on one thread it does.
o3d.utility.set_max_threads(1)

EPS = 0.05
"""The article's DBSCAN radius in metres: points closer than this are neighbours."""
MIN_POINTS = 10
"""The article's DBSCAN density: a point with this many neighbours within ``EPS`` (itself
included, as in scikit-learn's ``min_samples``) is a cluster's core point."""
NOISE = -1
"""Label of points DBSCAN leaves out of every cluster (the article's -1)."""
FLOOR = -2
"""Label this module gives the floor's points (removed before clustering)."""


@dataclass(eq=False)
class Segmentation:
    """One frame's point cloud, down-sampled, with the floor found and the rest clustered.

    Attributes
    ----------
    points : ndarray, (N, 3) float
        Down-sampled points in metres (optical frame).
    labels : ndarray, (N,) int
        Cluster of each point, ``0..`` in Open3D's order; :data:`NOISE` (-1) for DBSCAN's noise,
        :data:`FLOOR` (-2) for the floor plane's points.
    red : ndarray, (N,) bool
        Whether most of the pixels behind the point were the target colour (all False when no
        colour image was given).
    plane : ndarray, (4,) float or None
        The floor plane ``a x + b y + c z + d = 0`` (optical frame, unit normal pointing up), or
        ``None`` if no floor-like plane was found.
    """

    points: np.ndarray
    labels: np.ndarray
    red: np.ndarray
    plane: np.ndarray = None

    @property
    def clusters(self):
        """Number of clusters (labels ``0 .. clusters - 1``)."""
        return int(self.labels.max()) + 1 if len(self.labels) and self.labels.max() >= 0 else 0


@dataclass(eq=False)
class Ball3D:
    """The ball found in 3-D.

    Attributes
    ----------
    camera_xyz : ndarray, (3,)
        The ball's centre in metres in the camera's optical frame (x right, y down, z forward).
    base_xyz : ndarray, (3,)
        The same point in ``base_link`` (x forward, y left, z up, metres).
    points : ndarray, (M, 3)
        The ball's cluster: its red points in the optical frame, metres.
    """

    camera_xyz: np.ndarray
    base_xyz: np.ndarray
    points: np.ndarray

    @property
    def distance(self):
        """Horizontal distance in metres from the robot's centre (base_link origin) to the ball."""
        return math.hypot(self.base_xyz[0], self.base_xyz[1])


def _check_points(points, name="points"):
    if not isinstance(points, np.ndarray) or points.dtype.kind not in "fiu":
        raise TypeError(
            f"{name} must be a numpy array (N, 3) of metres, got {type(points).__name__}"
        )
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError(
            f"{name} must be finite (backproject drops invalid pixels), got NaN or inf"
        )
    return np.asarray(points, dtype=np.float64)


def _count(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def point_cloud(points):
    """An Open3D ``PointCloud`` of ``points`` ((N, 3) metres): the object the article clusters."""
    cloud = o3d.geometry.PointCloud()
    cloud.points = o3d.utility.Vector3dVector(_check_points(points))
    return cloud


def downsample(points, voxel=0.02, red=None):
    """One point per occupied cube of side ``voxel`` metres: the mean of the points inside.

    Open3D's ``voxel_down_sample``. It evens out the density (near surfaces have many more pixels
    than far ones) and cuts the work of everything after it.

    Parameters
    ----------
    points : ndarray, (N, 3)
    voxel : float
        Cube side in metres, > 0.
    red : ndarray, (N,) bool, optional
        A flag per point; the result's flag is True where most of a cube's points had it.

    Returns
    -------
    points : ndarray, (M, 3)
    red : ndarray, (M,) bool (all False when ``red`` was not given)
    """
    cloud = point_cloud(points)
    voxel = real_number("voxel", voxel, minimum=0, strict=True)
    if red is not None:
        red = np.asarray(red, dtype=bool)
        if red.shape != (len(cloud.points),):
            raise ValueError(
                f"red must have one flag per point, shape ({len(cloud.points)},), got {red.shape}"
            )
        # Open3D averages colours per voxel: the red channel becomes the share of red points.
        colours = np.zeros((len(red), 3))
        colours[:, 0] = red
        cloud.colors = o3d.utility.Vector3dVector(colours)
    small = cloud.voxel_down_sample(voxel)
    kept = np.asarray(small.points)
    share = np.asarray(small.colors)[:, 0] if red is not None else np.zeros(len(kept))
    return kept, share > 0.5


def remove_floor(
    points,
    distance=0.01,
    iterations=50,
    seed=0,
    base_from_camera=camera.Q1_BASE_FROM_CAMERA,
    floor_z=-0.033,
    band=0.05,
):
    """Find the floor with RANSAC (Open3D's ``segment_plane``) and mark its points.

    RANSAC fits planes through random triples of points and keeps the one most points lie
    within ``distance`` of. The largest plane in view is not always the floor (a wall a metre
    away has more points than the floor at 1 cm voxels), so the robot's own geometry says where
    to look: only points within ``band`` of where the floor should be (``floor_z`` in base_link)
    are candidates. RANSAC then fits the plane the floor really is (a tilted robot, a camera
    mounted a little off), and every point within ``distance`` of it is the floor's.

    Parameters
    ----------
    points : ndarray, (N, 3)
        Points in the optical frame, metres.
    distance : float
        Inlier distance in metres, > 0.
    iterations : int
        RANSAC trials, >= 1 (most candidates are floor, so few are needed).
    seed : int
        Seeds Open3D's random generator before the fit, so it repeats.
    base_from_camera : camera.Transform
        Where the camera is on the robot.
    floor_z : float
        The floor's height in base_link, metres (the Q1's axle is 3.3 cm above it).
    band : float
        Half-height in metres of the slab searched for the floor, > 0.

    Returns
    -------
    plane : ndarray (4,) or None
        ``a x + b y + c z + d = 0`` in the optical frame with the unit normal ``(a, b, c)``
        pointing up, or ``None`` if fewer than 3 points are candidates.
    floor : ndarray, (N,) bool
        The points within ``distance`` of the plane (all False if ``plane`` is None).
    """
    points = _check_points(points)
    distance = real_number("distance", distance, minimum=0, strict=True)
    iterations = _count("iterations", iterations, 1)
    seed = _count("seed", seed, 0)
    floor_z = real_number("floor_z", floor_z)
    band = real_number("band", band, minimum=0, strict=True)
    if not isinstance(base_from_camera, camera.Transform):
        raise TypeError(f"base_from_camera must be a camera.Transform, got {base_from_camera!r}")
    floor = np.zeros(len(points), bool)
    if len(points) == 0:
        return None, floor
    height = base_from_camera.apply(points)[:, 2]
    candidates = points[np.abs(height - floor_z) < band]
    if len(candidates) < 3:
        return None, floor
    o3d.utility.random.seed(seed)
    model, _ = point_cloud(candidates).segment_plane(distance, 3, iterations)
    plane = np.asarray(model, dtype=float).ravel()
    plane /= np.linalg.norm(plane[:3])
    up = base_from_camera.rotation.T @ np.array([0.0, 0.0, 1.0])  # base's up in the optical frame
    if plane[:3] @ up < 0:
        plane = -plane
    floor[:] = np.abs(points @ plane[:3] + plane[3]) < distance
    return plane, floor


def cluster(points, eps=EPS, min_points=MIN_POINTS):
    """DBSCAN labels of ``points``: Open3D's ``cluster_dbscan``, the article's call.

    A point with at least ``min_points`` points (itself included) within ``eps`` is a core
    point; core points within ``eps`` of each other share a cluster, and so do the other points
    within ``eps`` of a core point; the rest is noise (-1).

    Parameters
    ----------
    points : ndarray, (N, 3)
    eps : float
        Neighbourhood radius in metres, > 0 (article: 0.05).
    min_points : int
        Density for a core point, >= 1 (article: 10).

    Returns
    -------
    ndarray, (N,) int
        ``0, 1, ...`` per cluster, :data:`NOISE` for noise.
    """
    eps = real_number("eps", eps, minimum=0, strict=True)
    min_points = _count("min_points", min_points, 1)
    if len(points) == 0:
        return np.zeros(0, int)
    return np.asarray(point_cloud(points).cluster_dbscan(eps=eps, min_points=min_points), dtype=int)


def segment(
    depth,
    intrinsics,
    red_mask=None,
    voxel=0.02,
    eps=EPS,
    min_points=MIN_POINTS,
    floor_distance=0.01,
    base_from_camera=camera.Q1_BASE_FROM_CAMERA,
    seed=0,
):
    """Back-project, down-sample, remove the floor and cluster one depth frame.

    Parameters
    ----------
    depth : ndarray, (H, W) float
        Metres along the optical axis (``World.render_depth()``).
    intrinsics : camera.Intrinsics
        The depth camera's.
    red_mask : ndarray, (H, W) uint8 or bool, optional
        The colour image's target mask, pixel-aligned with ``depth`` (it marks red points).
    voxel : float
        Down-sampling cube side in metres, > 0 (``None``: no down-sampling).
    eps, min_points :
        DBSCAN's parameters (default the article's).
    floor_distance : float
        RANSAC inlier distance for the floor, metres.
    base_from_camera : camera.Transform
        The camera's pose on the robot.
    seed : int
        RANSAC's seed.

    Returns
    -------
    Segmentation
    """
    points = camera.backproject(depth, intrinsics)
    red = None
    if red_mask is not None:
        red = _pixel_flags(red_mask, depth)
    if voxel is None:
        red = np.zeros(len(points), bool) if red is None else red
    else:
        points, red = downsample(points, voxel, red)
    plane, floor = remove_floor(
        points, floor_distance, seed=seed, base_from_camera=base_from_camera
    )
    labels = np.full(len(points), FLOOR)
    labels[~floor] = cluster(points[~floor], eps, min_points)
    return Segmentation(points=points, labels=labels, red=red, plane=plane)


def _pixel_flags(mask, depth):
    """``mask`` at each pixel backproject keeps (same row-major order)."""
    if not isinstance(mask, np.ndarray) or mask.shape != depth.shape:
        raise ValueError(
            f"red_mask must be an array of the depth image's shape {depth.shape}, "
            f"got {getattr(mask, 'shape', type(mask).__name__)}"
        )
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(depth) & (depth > 0)
    return mask.astype(bool)[valid]


def pick_ball_cluster(labels, red):
    """The label of the cluster with the most red points, or ``None`` if no cluster has any.

    Noise and floor points (negative labels) never count; on a tie the lower label wins.

    Parameters
    ----------
    labels : ndarray, (N,) int
        Cluster per point (:func:`cluster`, :attr:`Segmentation.labels`).
    red : ndarray, (N,) bool
        Whether each point is the ball's colour.
    """
    labels, red = np.asarray(labels), np.asarray(red, dtype=bool)
    if labels.shape != red.shape or labels.ndim != 1:
        raise ValueError(
            f"labels and red must be 1-D of the same length, got {labels.shape} and {red.shape}"
        )
    counted = labels[red & (labels >= 0)]
    if counted.size == 0:
        return None
    return int(np.argmax(np.bincount(counted)))


def fit_sphere(points, radius=None):
    """The centre of the sphere through ``points`` (least squares), and its radius.

    A camera sees less than half of a ball, so the mean of the visible points lies in front of
    the centre: about 2/3 of the radius nearer the camera (for points spread evenly over the
    image of the ball). The fit finds the centre behind the surface instead.

    With ``radius`` unknown, the algebraic fit ``|p|^2 = 2 c.p + (r^2 - |c|^2)`` is linear in
    ``c``. With ``radius`` known (the course's ball: 0.04 m), Gauss-Newton on the geometric
    residuals ``|p - c| - radius`` from that start; knowing the radius makes the fit of a small
    noisy cap far steadier.

    Parameters
    ----------
    points : ndarray, (N, 3)
        Surface points in metres, N >= 4.
    radius : float or None
        The sphere's radius in metres if known, > 0.

    Returns
    -------
    centre : ndarray, (3,)
    radius : float
    """
    p = _check_points(points)
    if len(p) < 4:
        raise ValueError(f"points must hold at least 4 points to fit a sphere, got {len(p)}")
    a = np.column_stack((2 * p, np.ones(len(p))))
    solution, *_ = np.linalg.lstsq(a, (p**2).sum(axis=1), rcond=None)
    centre = solution[:3]
    fitted = math.sqrt(max(solution[3] + centre @ centre, 0.0))
    if radius is None:
        return centre, fitted
    radius = real_number("radius", radius, minimum=0, strict=True)
    mean = p.mean(axis=0)
    if not np.isfinite(centre).all() or abs(fitted - radius) > radius:
        # A nearly flat patch: the free fit is unreliable; start behind the mean along the view.
        centre = mean + (2 * radius / 3) * mean / np.linalg.norm(mean)
    for _ in range(20):
        offset = p - centre
        length = np.linalg.norm(offset, axis=1)
        length[length == 0] = 1e-12
        residual = length - radius
        jacobian = -offset / length[:, None]
        step, *_ = np.linalg.lstsq(jacobian, -residual, rcond=None)
        centre = centre + step
        if np.linalg.norm(step) < 1e-7:
            break
    return centre, radius


def find_ball_3d(
    bgr,
    depth,
    intrinsics,
    radius=0.04,
    base_from_camera=camera.Q1_BASE_FROM_CAMERA,
    voxel=0.02,
    eps=EPS,
    min_points=MIN_POINTS,
    ranges=vision.RED,
    seed=0,
):
    """The red ball in metres: colour says which cluster, depth says where.

    The colour image's target mask (the article's red ranges, opened and closed 5x5) marks the
    points; :func:`segment` clusters the depth frame; the cluster with the most red points is the
    ball (:func:`pick_ball_cluster`) and a sphere of ``radius`` fitted to its red points gives the
    centre (:func:`fit_sphere`). Works on any pinhole camera whose colour and depth images are
    pixel-aligned.

    Parameters
    ----------
    bgr : ndarray, (H, W, 3) uint8
        The colour image.
    depth : ndarray, (H, W) float
        The depth image (metres along the optical axis), pixel-aligned with ``bgr``.
    intrinsics : camera.Intrinsics
        The camera's.
    radius : float or None
        The ball's radius in metres (the course's: 0.04, ``sim.BALL_RADIUS``); ``None`` fits it.
    base_from_camera : camera.Transform
        ``base_link <- optical frame`` (default the Q1's).
    voxel, eps, min_points, seed :
        As in :func:`segment`.
    ranges :
        HSV ranges of the ball's colour (default the article's red).

    Returns
    -------
    Ball3D or None
        ``None`` when no cluster has red points, or the ball has fewer than 4.
    """
    mask = vision.clean_mask(vision.hsv_mask(bgr, ranges))
    if mask.shape != getattr(depth, "shape", None):
        raise ValueError(
            f"bgr and depth must be pixel-aligned images of one size, got "
            f"{mask.shape} and {getattr(depth, 'shape', type(depth).__name__)}"
        )
    frame = segment(
        depth,
        intrinsics,
        mask,
        voxel,
        eps,
        min_points,
        base_from_camera=base_from_camera,
        seed=seed,
    )
    label = pick_ball_cluster(frame.labels, frame.red)
    if label is None:
        return None
    ball = frame.points[(frame.labels == label) & frame.red]
    if len(ball) < 4:
        return None
    centre, _ = fit_sphere(ball, radius)
    return Ball3D(camera_xyz=centre, base_xyz=base_from_camera.apply(centre), points=ball)
