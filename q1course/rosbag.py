"""Episodes as real ROS 2 bags, and reading any ROS 2 bag.

Both use rosbag2 (a folder with ``metadata.yaml`` and one storage file) and ROS 2
Humble's message definitions, through the ``rosbags`` library — no ROS installation needed.

Episode -> bag. :class:`EpisodeBag` is given to :func:`q1course.loop.follow` as ``on_frame``
and streams each camera frame to disk as it is rendered; :meth:`EpisodeBag.finish` then writes
the rest from the :class:`~q1course.loop.Episode`. The topics (:data:`TOPICS`) are the
article's graph plus what a real robot publishes beside it::

    /camera/image_raw    sensor_msgs/msg/Image (bgr8) or CompressedImage (jpeg), frame camera_frame
    /camera/camera_info  sensor_msgs/msg/CameraInfo: K and P from the simulated camera's intrinsics
    /target_position     geometry_msgs/msg/PointStamped, frame camera_frame, stamp = the image's
    /cmd_vel             geometry_msgs/msg/Twist
    /odom                nav_msgs/msg/Odometry, odom -> base_link
    /tf, /tf_static      tf2_msgs/msg/TFMessage: odom -> base_link per frame; base_link ->
                         camera_link -> camera_frame (the optical frame) once, latched

Stamps are simulation time (``world.time`` in nanoseconds, starting near 0): play the bag with
``ros2 bag play BAG --clock`` and run nodes with ``use_sim_time:=true``. Every message is logged
at its header stamp, except the detector's and controller's outputs, which are logged when the
loop's command latency says they exist (``latency_frames / camera_hz`` after the image): so
"log time minus the image stamp" in the bag is the loop's latency, measured the way one measures
it on a real robot. The odometry is the simulator's true pose (a real robot's drifts).

Any bag -> messages. :func:`read_messages` and :func:`read_images` read any ROS 2 bag (sqlite3,
which Humble's ``ros2 bag record`` writes by default, or MCAP; ``Image`` in bgr8 / rgb8 or
``CompressedImage`` in jpeg / png), with a clear :class:`BagError` for a bag that cannot be used;
:mod:`q1course.bag_detections` runs the course's detector over them (``q1course detect-bag``).
"""

import functools
import math
import shutil
from pathlib import Path

import cv2
import numpy as np

IMAGE_TOPIC = "/camera/image_raw"
TOPICS = {
    IMAGE_TOPIC: "sensor_msgs/msg/Image",
    "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "/target_position": "geometry_msgs/msg/PointStamped",
    "/cmd_vel": "geometry_msgs/msg/Twist",
    "/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
}
"""The topics of an episode's bag and their types (``/camera/image_raw`` is
``sensor_msgs/msg/CompressedImage`` when the bag is written with ``compressed=True``)."""

CAMERA_FRAME = "camera_frame"
"""The article's frame id for the image and ``/target_position``: the optical frame (x right,
y down, z forward, as ROS's ``*_optical_frame`` convention)."""

_BAG_VERSION = 8  # rosbag2 metadata v8 keeps QoS as a YAML string, the form Humble reads
_DEFAULT_QOS_TIME = (0, 0)  # rmw's "unspecified": the middleware's default


class BagError(ValueError):
    """A bag that cannot be used: missing, truncated, without the topic, or of the wrong type."""


@functools.lru_cache(maxsize=1)
def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _msg(msgtype, **fields):
    return _typestore().types[msgtype](**fields)


def _ns(seconds):
    """Simulated seconds as whole nanoseconds (the rosbag2 clock)."""
    return round(float(seconds) * 1e9)


def _header(ns, frame_id):
    stamp = _msg("builtin_interfaces/msg/Time", sec=ns // 10**9, nanosec=ns % 10**9)
    return _msg("std_msgs/msg/Header", stamp=stamp, frame_id=frame_id)


def stamp_ns(header):
    """A ROS ``std_msgs/Header``'s stamp as integer nanoseconds."""
    return int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec)


def _vector(x=0.0, y=0.0, z=0.0):
    return _msg("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=float(z))


def _quaternion(q):
    """``q`` as ``(w, x, y, z)`` (MuJoCo's order) -> geometry_msgs/Quaternion (x, y, z, w)."""
    w, x, y, z = (float(v) for v in q)
    return _msg("geometry_msgs/msg/Quaternion", x=x, y=y, z=z, w=w)


def _yaw_quaternion(yaw):
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


# (w, x, y, z) turns between camera frames: MuJoCo's camera (x right, y up, looking along -z) ->
# camera_link, REP 103's body axes for the camera (x forward, y left, z up); camera_link -> the
# optical frame (x right, y down, z forward), the fixed turn ROS camera drivers publish.
_MUJOCO_CAMERA_TO_LINK = (0.5, -0.5, 0.5, 0.5)
_LINK_TO_OPTICAL = (0.5, -0.5, 0.5, -0.5)


def _quat_multiply(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _transform(ns, parent, child, xyz, q):
    transform = _msg(
        "geometry_msgs/msg/Transform", translation=_vector(*xyz), rotation=_quaternion(q)
    )
    return _msg(
        "geometry_msgs/msg/TransformStamped",
        header=_header(ns, parent),
        child_frame_id=child,
        transform=transform,
    )


def _twist(linear_x, angular_z):
    return _msg("geometry_msgs/msg/Twist", linear=_vector(linear_x), angular=_vector(z=angular_z))


def _point(ns, x, y):
    point = _msg("geometry_msgs/msg/Point", x=float(x), y=float(y), z=0.0)
    return _msg("geometry_msgs/msg/PointStamped", header=_header(ns, CAMERA_FRAME), point=point)


def _camera_info(ns, intrinsics):
    k = np.array([intrinsics.fx, 0, intrinsics.cx, 0, intrinsics.fy, intrinsics.cy, 0, 0, 1.0])
    p = np.array(
        [intrinsics.fx, 0, intrinsics.cx, 0, 0, intrinsics.fy, intrinsics.cy, 0, 0, 0, 1.0, 0]
    )
    roi = _msg(
        "sensor_msgs/msg/RegionOfInterest",
        x_offset=0,
        y_offset=0,
        height=0,
        width=0,
        do_rectify=False,
    )
    # A simulated pinhole has no distortion: plumb_bob with five zeros, as camera_calibration
    # writes for a perfect lens.
    return _msg(
        "sensor_msgs/msg/CameraInfo",
        header=_header(ns, CAMERA_FRAME),
        height=intrinsics.height,
        width=intrinsics.width,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=k,
        r=np.eye(3).ravel(),
        p=p,
        binning_x=0,
        binning_y=0,
        roi=roi,
    )


def _image(ns, bgr, compressed, jpeg_quality):
    header = _header(ns, CAMERA_FRAME)
    if compressed:
        ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
        if not ok:
            raise ValueError("OpenCV could not encode the camera image as JPEG")
        # image_transport's compressed format string for a bgr8 image encoded as JPEG.
        return _msg(
            "sensor_msgs/msg/CompressedImage",
            header=header,
            format="bgr8; jpeg compressed bgr8",
            data=data.ravel(),
        )
    height, width = bgr.shape[:2]
    return _msg(
        "sensor_msgs/msg/Image",
        header=header,
        height=height,
        width=width,
        encoding="bgr8",
        is_bigendian=0,
        step=3 * width,
        data=np.ascontiguousarray(bgr).reshape(-1),
    )


def _qos(durability):
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    default = QosTime(*_DEFAULT_QOS_TIME)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=1 if durability == "latched" else 10,
        reliability=QosReliability.RELIABLE,
        durability=(
            QosDurability.TRANSIENT_LOCAL if durability == "latched" else QosDurability.VOLATILE
        ),
        deadline=default,
        lifespan=default,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=default,
        avoid_ros_namespace_conventions=False,
    )


class _BagWriter:
    """A rosbag2 writer with one connection per topic, serialising with Humble's typestore."""

    def __init__(self, path, topics, storage="mcap"):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(
                f"bag folder {str(self.path)!r} already exists: rosbag2 "
                f"writers create a new folder (remove it or choose another)"
            )
        if not self.path.parent.is_dir():
            raise FileNotFoundError(
                f"the bag's parent folder {str(self.path.parent)!r} does not exist"
            )
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
        self._writer = Writer(self.path, version=_BAG_VERSION, storage_plugin=plugin)
        self._writer.open()
        self._connections = {}
        for topic, msgtype in topics.items():
            qos = [_qos("latched" if topic == "/tf_static" else "volatile")]
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=_typestore(), offered_qos_profiles=qos
            )
        self.counts = dict.fromkeys(topics, 0)

    def write(self, topic, log_ns, message):
        connection = self._connections[topic]
        data = _typestore().serialize_cdr(message, connection.msgtype)
        self._writer.write(connection, log_ns, data)
        self.counts[topic] += 1

    def close(self):
        self._writer.close()

    def abort(self):
        """Stop writing and remove the half-written bag folder (this writer created it)."""
        self._writer.abort()
        shutil.rmtree(self.path, ignore_errors=True)


# --- Episode -> bag ----------------------------------------------------------------------------
class EpisodeBag:
    """Write one episode of :func:`q1course.loop.follow` as a rosbag2, frame by frame.

    Use it as ``follow``'s ``on_frame`` (images go to disk as they are rendered, so a long
    episode does not fill memory), then call :meth:`finish` with the episode::

        with EpisodeBag("run_bag", world) as bag:
            episode = follow(world, on_frame=bag.on_frame)
            bag.finish(episode)

    Leaving the ``with`` block without :meth:`finish` (an exception, for example) removes the
    half-written folder.

    Parameters
    ----------
    path : str or Path
        The bag folder to create (it must not exist; its parent must).
    world : sim.World
        The world the episode runs in: its camera intrinsics (``/camera/camera_info``), the
        camera's mounting on the robot (``/tf_static``) and the wheel radius (the height of
        ``base_link``, the wheel axle, above the floor).
    compressed : bool
        Write ``/camera/image_raw`` as ``sensor_msgs/msg/CompressedImage`` (JPEG), about 10 to 20
        times smaller than raw ``bgr8``, instead of ``sensor_msgs/msg/Image``.
    jpeg_quality : int
        JPEG quality 1..100 when ``compressed`` (default 90).
    storage : {"mcap", "sqlite3"}
        rosbag2 storage; MCAP by default (Foxglove opens it; Humble plays it with the
        ``ros-humble-rosbag2-storage-mcap`` plugin).
    """

    def __init__(self, path, world, *, compressed=False, jpeg_quality=90, storage="mcap"):
        if storage not in ("mcap", "sqlite3"):
            raise ValueError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}")
        if (
            isinstance(jpeg_quality, bool)
            or not isinstance(jpeg_quality, int)
            or not (1 <= jpeg_quality <= 100)
        ):
            raise ValueError(f"jpeg_quality must be an int in 1..100, got {jpeg_quality!r}")
        for name in ("intrinsics", "model", "wheel_radius", "track_width"):
            if not hasattr(world, name):
                raise TypeError(f"world must be a q1course.sim.World, got {type(world).__name__}")
        self.intrinsics = world.intrinsics
        camera = world.model.camera("q1_camera")
        self._camera_xyz = tuple(float(v) for v in camera.pos)
        # camera_link carries the mounting (a tilted camera tilts camera_link), so that
        # camera_link -> optical frame is the fixed turn a real camera driver publishes.
        mount = _quat_multiply(tuple(float(v) for v in camera.quat), _MUJOCO_CAMERA_TO_LINK)
        sign = 1.0 if mount[0] >= 0 else -1.0  # the same turn with w >= 0, and no -0.0
        self._camera_quat = tuple(sign * v + 0.0 for v in mount)
        self._wheel_radius = float(world.wheel_radius)
        self._track_width = float(world.track_width)
        self.compressed = bool(compressed)
        self.jpeg_quality = jpeg_quality
        topics = dict(TOPICS)
        if self.compressed:
            topics[IMAGE_TOPIC] = "sensor_msgs/msg/CompressedImage"
        self.path = Path(path)
        self._bag = _BagWriter(self.path, topics, storage)
        self._times = []
        self._finished = False

    def on_frame(self, t, image, target, command):
        """``follow``'s hook: write the camera image and its ``CameraInfo`` stamped ``t`` (s)."""
        if self._finished:
            raise RuntimeError("this EpisodeBag is finished; make a new one for another episode")
        ns = _ns(t)
        self._bag.write(IMAGE_TOPIC, ns, _image(ns, image, self.compressed, self.jpeg_quality))
        self._bag.write("/camera/camera_info", ns, _camera_info(ns, self.intrinsics))
        self._times.append(t)

    def finish(self, episode):
        """Write targets, commands, odometry and transforms from ``episode``, and close the bag.

        ``episode`` must be the one whose frames went through :meth:`on_frame`.

        Returns
        -------
        dict
            Messages written per topic.
        """
        if self._finished:
            raise RuntimeError("this EpisodeBag is already finished")
        if len(self._times) != episode.frames or not np.array_equal(self._times, episode.time):
            raise ValueError(
                f"episode has {episode.frames} frames but {len(self._times)} went "
                f"through on_frame: pass bag.on_frame to the follow() that made it"
            )
        from q1course.loop import body_twist  # loop loads MuJoCo; detect_bag does not need it

        bag = self._bag
        delay = episode.latency_frames / episode.camera_hz
        start = _ns(episode.time[0]) if episode.frames else 0
        mount = _transform(start, "base_link", "camera_link", self._camera_xyz, self._camera_quat)
        optical = _transform(start, "camera_link", CAMERA_FRAME, (0.0, 0.0, 0.0), _LINK_TO_OPTICAL)
        bag.write("/tf_static", start, _msg("tf2_msgs/msg/TFMessage", transforms=[mount, optical]))

        previous = (0.0, 0.0)  # wheels at rest before the first frame
        for k in range(episode.frames):
            ns = _ns(episode.time[k])
            acted = _ns(episode.time[k] + delay)
            if not episode.lost[k]:
                bag.write(
                    "/target_position", acted, _point(ns, episode.target_x[k], episode.target_y[k])
                )
            bag.write("/cmd_vel", acted, _twist(episode.linear_x[k], episode.angular_z[k]))
            xyz = (episode.robot_x[k], episode.robot_y[k], self._wheel_radius)
            q = _yaw_quaternion(episode.robot_yaw[k])
            moving = body_twist(*previous, self._wheel_radius, self._track_width)
            bag.write("/odom", ns, self._odometry(ns, xyz, q, moving))
            bag.write(
                "/tf",
                ns,
                _msg(
                    "tf2_msgs/msg/TFMessage",
                    transforms=[_transform(ns, "odom", "base_link", xyz, q)],
                ),
            )
            previous = (episode.wheel_left[k], episode.wheel_right[k])
        bag.close()
        self._finished = True
        return dict(bag.counts)

    @staticmethod
    def _odometry(ns, xyz, q, moving):
        pose = _msg(
            "geometry_msgs/msg/Pose",
            position=_msg(
                "geometry_msgs/msg/Point", x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])
            ),
            orientation=_quaternion(q),
        )
        return _msg(
            "nav_msgs/msg/Odometry",
            header=_header(ns, "odom"),
            child_frame_id="base_link",
            pose=_msg("geometry_msgs/msg/PoseWithCovariance", pose=pose, covariance=np.zeros(36)),
            twist=_msg(
                "geometry_msgs/msg/TwistWithCovariance",
                twist=_twist(moving.linear_x, moving.angular_z),
                covariance=np.zeros(36),
            ),
        )

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if not self._finished:
            self._bag.abort()
        return False


# --- reading any ROS 2 bag ---------------------------------------------------------------------
def _reader(bag):
    """An open ``rosbags`` AnyReader on ``bag`` (folder, .mcap or .db3), errors as BagError."""
    from rosbags.highlevel import AnyReader

    path = Path(bag)
    if not path.exists():
        raise BagError(
            f"bag {str(path)!r} does not exist (expected a rosbag2 folder with "
            f"metadata.yaml, or a .mcap / .db3 file)"
        )
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise BagError(
            f"bag folder {str(path)!r} has no metadata.yaml: it is not a rosbag2 "
            f"(pass the folder `ros2 bag record` wrote, or its .mcap / .db3 file)"
        )
    if path.is_file() and path.suffix not in (".mcap", ".db3"):
        raise BagError(f"bag {str(path)!r} is neither a rosbag2 folder nor a .mcap / .db3 file")
    # Humble's sqlite3 bags carry no message definitions: decode them with Humble's.
    reader = AnyReader([path], default_typestore=_typestore())
    try:
        reader.open()
    except Exception as err:  # noqa: BLE001 - rosbags, sqlite3, struct: many kinds
        raise BagError(
            f"cannot read bag {str(path)!r} (truncated or not a rosbag2?): "
            f"{type(err).__name__}: {err}"
        ) from None
    return reader


def bag_topics(bag):
    """The topics of a ROS 2 bag: ``{topic: (message type, message count)}``, sorted by name."""
    reader = _reader(bag)
    try:
        return {
            topic: (info.msgtype, info.msgcount) for topic, info in sorted(reader.topics.items())
        }
    finally:
        reader.close()


def _connections(reader, bag, topic, msgtypes):
    found = [c for c in reader.connections if c.topic == topic]
    if not found:
        listed = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(reader.topics.items()))
        raise BagError(f"bag {str(bag)!r} has no topic {topic!r}; its topics: {listed or 'none'}")
    wrong = sorted({c.msgtype for c in found} - set(msgtypes))
    if wrong:
        raise BagError(
            f"topic {topic!r} in bag {str(bag)!r} has type {wrong[0]}, expected "
            f"{' or '.join(msgtypes)}"
        )
    return found


def read_messages(bag, topic, msgtypes=None):
    """Yield ``(log_ns, message)`` for every message on ``topic``, in log-time order.

    ``msgtypes`` (e.g. ``("geometry_msgs/msg/PointStamped",)``) lists the accepted types; a
    topic of another type raises :class:`BagError`, as does a topic the bag does not have.
    """
    reader = _reader(bag)
    try:
        connections = _connections(
            reader, bag, topic, msgtypes or sorted({c.msgtype for c in reader.connections})
        )
        try:
            for connection, log_ns, raw in reader.messages(connections=connections):
                yield log_ns, reader.deserialize(raw, connection.msgtype)
        except BagError:
            raise
        except Exception as err:  # noqa: BLE001 - as in _reader: a broken file, many kinds
            raise BagError(
                f"bag {str(bag)!r} is damaged while reading {topic!r} (truncated?): "
                f"{type(err).__name__}: {err}"
            ) from None
    finally:
        reader.close()


_IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")


def image_to_bgr(message):
    """A ``sensor_msgs/Image`` (bgr8, rgb8) or ``CompressedImage`` (jpeg, png) as BGR uint8.

    Raises :class:`BagError` for encodings a colour detector cannot use (mono8 and the rest),
    naming the encoding.
    """
    if hasattr(message, "encoding"):
        encoding = message.encoding.lower()
        if encoding.startswith("mono") or encoding in ("8uc1", "16uc1", "32fc1"):
            raise BagError(
                f"image encoding {message.encoding!r} is single-channel (grey or "
                f"depth): the colour detector needs bgr8 or rgb8 images (record the "
                f"camera's colour stream)"
            )
        if encoding not in ("bgr8", "rgb8"):
            raise BagError(
                f"image encoding {message.encoding!r} is not supported: use bgr8 or "
                f"rgb8 (or a jpeg / png CompressedImage)"
            )
        height, width, step = int(message.height), int(message.width), int(message.step)
        data = np.asarray(message.data, dtype=np.uint8)
        if width == 0 or height == 0 or step < 3 * width or data.size < step * height:
            raise BagError(
                f"{encoding} image of {width}x{height} with step {step} has "
                f"{data.size} bytes of data, expected {step * height} (step >= "
                f"{3 * width})"
            )
        rows = data[: step * height].reshape(height, step)[:, : 3 * width]
        image = rows.reshape(height, width, 3)
        if encoding == "rgb8":
            return cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
        return np.ascontiguousarray(image)
    form = message.format.lower()
    if form.startswith("mono") or "compresseddepth" in form or "16uc1" in form:
        raise BagError(
            f"compressed image format {message.format!r} is not a colour image: the "
            f"colour detector needs bgr8 / rgb8 jpeg or png"
        )
    if not any(name in form for name in ("jpeg", "jpg", "png")):
        raise BagError(
            f"compressed image format {message.format!r} is not supported: use jpeg or png"
        )
    # image_transport's compressed plugin encodes colour as bgr8, so imdecode's BGR is right
    # for "rgb8; jpeg compressed bgr8" too; a plain "jpeg" / "png" file is BGR for OpenCV.
    image = cv2.imdecode(np.asarray(message.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise BagError(
            f"compressed image ({message.format!r}, {len(message.data)} bytes) could not be decoded"
        )
    return image


def read_images(bag, topic=IMAGE_TOPIC):
    """Yield ``(stamp_ns, log_ns, bgr)`` for every image on ``topic`` of a ROS 2 bag.

    ``stamp_ns`` is the image's header stamp, ``log_ns`` when the bag recorded it (both integer
    nanoseconds); ``bgr`` is an (H, W, 3) uint8 array (see :func:`image_to_bgr`).
    """
    for log_ns, message in read_messages(bag, topic, _IMAGE_TYPES):
        try:
            image = image_to_bgr(message)
        except BagError as err:
            raise BagError(
                f"{topic!r} in {str(bag)!r} at stamp {stamp_ns(message.header)} ns: {err}"
            ) from None
        yield stamp_ns(message.header), log_ns, image
