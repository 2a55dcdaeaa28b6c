"""q1course.rosbag: episodes as ROS 2 bags, read back independently; detect-bag on others' bags.

The bags q1course writes (with ``rosbags``) are read back with a second, independent reader:
the ``mcap`` package and ``mcap-ros2-support``'s CDR decoder. The bags detect-bag reads are
written by other tools: ``mcap-ros2-support``'s writer (a bare .mcap with hand-written message
definitions) and, for Humble's default sqlite3 storage, a .db3 built here with ``sqlite3`` and
hand-packed CDR bytes in the layout ``ros2 bag record`` uses on Humble (no message definitions,
metadata version 5).
"""

import csv
import glob
import json
import math
import shutil
import sqlite3
import struct

import cv2
import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as McapRos2Writer

from q1course import bag_detections, images, rosbag, vision
from q1course.controller import PController
from q1course.loop import follow
from q1course.sim import World

SEED, DURATION, LATENCY = 3, 1.5, 1.0


# --- an episode written as two bags (raw and JPEG) ----------------------------------------------
@pytest.fixture(scope="module")
def written(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bags")
    calls = []
    with World(seed=SEED, width=320, height=240) as world:
        ball_z = float(world.data.xpos[world.model.body("ball").id][2])
        # The camera's viewing direction on the robot (MuJoCo cameras look along their -z).
        view = -world.model.cam_mat0[world.model.camera("q1_camera").id].reshape(3, 3)[:, 2]
        with (
            rosbag.EpisodeBag(folder / "raw", world) as raw,
            rosbag.EpisodeBag(folder / "jpeg", world, compressed=True) as jpeg,
        ):

            def both(t, image, target, command):
                calls.append((t, image.shape, target, command))
                raw.on_frame(t, image, target, command)
                jpeg.on_frame(t, image, target, command)

            episode = follow(world, duration=DURATION, latency_frames=LATENCY, on_frame=both)
            counts = raw.finish(episode)
            jpeg.finish(episode)
    return {
        "folder": folder,
        "episode": episode,
        "counts": counts,
        "calls": calls,
        "ball_z": ball_z,
        "view": view,
        "intrinsics": world.intrinsics,
    }


def _independent(bag_folder):
    """{topic: [(log_time, message)]}, schema names and channel counts, via mcap + mcap_ros2."""
    (path,) = glob.glob(str(bag_folder / "*.mcap"))
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        messages = {}
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
    return types, messages


@pytest.fixture(scope="module")
def raw(written):
    return _independent(written["folder"] / "raw")


def _ns(header):
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def test_on_frame_is_called_once_per_frame_with_what_the_loop_decided(written):
    episode, calls = written["episode"], written["calls"]
    assert len(calls) == episode.frames == round(DURATION * 30)
    assert [c[0] for c in calls] == list(episode.time)
    assert all(shape == (240, 320, 3) for _, shape, _, _ in calls)
    assert [c[3].angular_z for c in calls] == list(episode.angular_z)
    found = [c[2] is not None for c in calls]
    assert found == list(~episode.lost)


def test_topics_types_and_counts(written, raw):
    types, messages = raw
    assert types == rosbag.TOPICS
    frames, found = written["episode"].frames, int((~written["episode"].lost).sum())
    expected = {topic: frames for topic in rosbag.TOPICS}
    expected.update({"/target_position": found, "/tf_static": 1})
    assert {topic: len(m) for topic, m in messages.items()} == expected
    assert written["counts"] == expected
    jpeg_types, _ = _independent(written["folder"] / "jpeg")
    assert jpeg_types["/camera/image_raw"] == "sensor_msgs/msg/CompressedImage"


def test_metadata_is_rosbag2_mcap_with_a_latched_tf_static(written):
    info = yaml.safe_load((written["folder"] / "raw" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert (info["version"], info["storage_identifier"]) == (8, "mcap")
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/camera/image_raw"]["message_count"] == written["episode"].frames
    qos = yaml.safe_load(topics["/tf_static"]["topic_metadata"]["offered_qos_profiles"])
    # What tf2's static broadcaster offers: reliable (1), transient local (1), keep last (1), 1.
    assert (qos[0]["reliability"], qos[0]["durability"], qos[0]["history"], qos[0]["depth"]) == (
        1,
        1,
        1,
        1,
    )
    assert (
        yaml.safe_load(topics["/tf"]["topic_metadata"]["offered_qos_profiles"])[0]["durability"]
        == 2
    )  # volatile


def test_stamps_are_simulation_time_and_outputs_arrive_one_latency_later(written, raw):
    episode = written["episode"]
    _, messages = raw
    frame_ns = [round(t * 1e9) for t in episode.time]
    images_ = messages["/camera/image_raw"]
    assert [log for log, _ in images_] == frame_ns
    assert [_ns(m.header) for _, m in images_] == frame_ns
    assert {m.header.frame_id for _, m in images_} == {"camera_frame"}
    assert [_ns(m.header) for _, m in messages["/camera/camera_info"]] == frame_ns
    latency_ns = LATENCY / episode.camera_hz * 1e9
    found = [ns for ns, lost in zip(frame_ns, episode.lost) if not lost]
    targets = messages["/target_position"]
    assert [_ns(m.header) for _, m in targets] == found  # the image's stamp, copied
    assert np.allclose([log - _ns(m.header) for log, m in targets], latency_ns, atol=1)
    assert np.allclose(
        np.array([log for log, _ in messages["/cmd_vel"]]) - frame_ns, latency_ns, atol=1
    )
    assert [_ns(m.header) for _, m in messages["/odom"]] == frame_ns


def test_values_match_the_episode(written, raw):
    episode = written["episode"]
    _, messages = raw
    seen = ~episode.lost
    points = [m.point for _, m in messages["/target_position"]]
    assert [p.x for p in points] == list(episode.target_x[seen])
    assert [p.y for p in points] == list(episode.target_y[seen])
    assert {p.z for p in points} == {0.0}
    twists = [m for _, m in messages["/cmd_vel"]]
    assert [t.linear.x for t in twists] == list(episode.linear_x)
    assert [t.angular.z for t in twists] == list(episode.angular_z)
    for _, odom in messages["/odom"][:1]:
        assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    poses = [m.pose.pose for _, m in messages["/odom"]]
    assert np.allclose([p.position.x for p in poses], episode.robot_x)
    assert np.allclose([p.position.y for p in poses], episode.robot_y)
    yaw = [2 * math.atan2(p.orientation.z, p.orientation.w) for p in poses]
    assert np.allclose(np.unwrap(yaw), np.unwrap(episode.robot_yaw))
    tf = [m.transforms[0] for _, m in messages["/tf"]]
    assert {(t.header.frame_id, t.child_frame_id) for t in tf} == {("odom", "base_link")}
    assert np.allclose([t.transform.translation.x for t in tf], episode.robot_x)


def test_odometry_twist_agrees_with_the_motion_of_the_pose(written, raw):
    # Independent of how the twist was computed: integrate the pose's own change.
    episode = written["episode"]
    _, messages = raw
    odom = [m for _, m in messages["/odom"]]
    v = np.array([m.twist.twist.linear.x for m in odom])
    w = np.array([m.twist.twist.angular.z for m in odom])
    dt = np.diff(episode.time)
    yaw_rate = np.diff(np.unwrap(episode.robot_yaw)) / dt
    speed = np.hypot(np.diff(episode.robot_x), np.diff(episode.robot_y)) / dt
    moving = slice(5, None)  # after the wheels have spun up
    assert np.abs(w[1:][moving] - yaw_rate[moving]).mean() < 0.15
    assert np.abs(v[1:][moving] - speed[moving]).mean() < 0.02
    assert (v[0], w[0]) == (0.0, 0.0)  # at rest before the first command


def test_raw_images_decode_to_the_frames_the_detector_saw(written, raw):
    episode = written["episode"]
    _, messages = raw
    for k, (_, image) in enumerate(messages["/camera/image_raw"]):
        assert (image.encoding, image.height, image.width, image.step) == ("bgr8", 240, 320, 960)
        bgr = np.frombuffer(bytes(image.data), np.uint8).reshape(240, 320, 3)
        target = vision.find_target(bgr)
        if episode.lost[k]:
            assert target is None
        else:
            assert (target.x, target.y) == (episode.target_x[k], episode.target_y[k])


def test_jpeg_images_are_smaller_and_nearly_the_same(written):
    _, messages = _independent(written["folder"] / "jpeg")
    episode = written["episode"]
    sizes = []
    for k, (_, image) in enumerate(messages["/camera/image_raw"]):
        assert image.format == "bgr8; jpeg compressed bgr8"
        bgr = cv2.imdecode(np.frombuffer(bytes(image.data), np.uint8), cv2.IMREAD_COLOR)
        sizes.append(len(image.data))
        target = vision.find_target(bgr)
        if not episode.lost[k]:
            assert abs(target.x - episode.target_x[k]) < 1.5
    assert max(sizes) < 320 * 240 * 3 / 8


def _rotation(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_tf_tree_and_camera_info_project_the_true_ball_onto_the_detected_pixel(written, raw):
    """Ground truth -> /tf -> /tf_static -> K of /camera/camera_info lands on /target_position."""
    episode = written["episode"]
    _, messages = raw
    ((_, static),) = messages["/tf_static"]
    chain = {(t.header.frame_id, t.child_frame_id): t.transform for t in static.transforms}
    assert set(chain) == {("base_link", "camera_link"), ("camera_link", "camera_frame")}
    info = messages["/camera/camera_info"][0][1]
    k = np.array(info.k).reshape(3, 3)
    assert np.allclose(
        k,
        [
            [written["intrinsics"].fx, 0, written["intrinsics"].cx],
            [0, written["intrinsics"].fy, written["intrinsics"].cy],
            [0, 0, 1],
        ],
    )
    targets = {_ns(m.header): m.point for _, m in messages["/target_position"]}
    checked = 0
    for (_, odom_tf), t, bx, by in zip(
        messages["/tf"], episode.time, episode.ball_x, episode.ball_y
    ):
        point = targets.get(round(t * 1e9))
        if point is None:
            continue
        p = np.array([bx, by, written["ball_z"]])
        for key in (
            ("odom", "base_link"),
            ("base_link", "camera_link"),
            ("camera_link", "camera_frame"),
        ):
            transform = odom_tf.transforms[0].transform if key[0] == "odom" else chain[key]
            offset = transform.translation
            p = _rotation(transform.rotation).T @ (p - [offset.x, offset.y, offset.z])
        assert p[2] > 0  # in front of the camera
        u, v = (k @ (p / p[2]))[:2]
        assert abs(u - point.x) < 3 and abs(v - point.y) < 3
        checked += 1
    assert checked > 20


def test_camera_info_is_an_undistorted_pinhole_with_the_worlds_intrinsics(written, raw):
    _, messages = raw
    i = written["intrinsics"]
    for _, info in messages["/camera/camera_info"][:3]:
        assert (info.width, info.height) == (320, 240)
        assert info.header.frame_id == "camera_frame"
        # sensor_msgs/CameraInfo: plumb_bob with five zeros is a lens without distortion; R is
        # the identity for a monocular camera, and P = [K | 0].
        assert info.distortion_model == "plumb_bob" and list(info.d) == [0.0] * 5
        assert np.array_equal(np.reshape(info.r, (3, 3)), np.eye(3))
        assert np.allclose(
            np.reshape(info.p, (3, 4)), [[i.fx, 0, i.cx, 0], [0, i.fy, i.cy, 0], [0, 0, 1, 0]]
        )


def test_camera_link_is_the_camera_body_and_the_optical_turn_is_rep_103s(written, raw):
    ((_, static),) = raw[1]["/tf_static"]
    chain = {(t.header.frame_id, t.child_frame_id): t.transform for t in static.transforms}
    optical = chain[("camera_link", "camera_frame")].rotation
    # The fixed turn body axes -> optical axes every ROS camera driver publishes (xyzw).
    assert np.allclose([optical.x, optical.y, optical.z, optical.w], [-0.5, 0.5, -0.5, 0.5])
    # camera_link's x axis (forward, REP 103) is where the camera looks on the robot.
    mount = _rotation(chain[("base_link", "camera_link")].rotation)
    assert np.allclose(mount[:, 0], written["view"])


def test_a_failed_episode_leaves_no_half_written_bag(tmp_path):
    with (
        World(seed=0, width=64, height=48) as world,
        pytest.raises(ZeroDivisionError),
        rosbag.EpisodeBag(tmp_path / "broken", world) as bag,
    ):
        follow(world, duration=0.1, on_frame=lambda *a: (bag.on_frame(*a), 1 / 0))
    assert not (tmp_path / "broken").exists()


def test_episode_bag_refuses_an_existing_folder_and_a_mismatched_episode(tmp_path, written):
    (tmp_path / "there").mkdir()
    with World(seed=0, width=64, height=48) as world:
        with pytest.raises(FileExistsError, match="already exists"):
            rosbag.EpisodeBag(tmp_path / "there", world)
        with pytest.raises(ValueError, match="storage"):
            rosbag.EpisodeBag(tmp_path / "x", world, storage="bag")
        with (
            rosbag.EpisodeBag(tmp_path / "other", world) as bag,
            pytest.raises(ValueError, match="went through on_frame"),
        ):
            bag.finish(written["episode"])
    with pytest.raises(TypeError, match="sim.World"):
        rosbag.EpisodeBag(tmp_path / "y", object())


def test_follow_bag_on_the_command_line(tmp_path, capsys):
    from q1course.replay import main

    args = [
        "--seed",
        "1",
        "--duration",
        "0.5",
        "--width",
        "160",
        "--height",
        "120",
        "--no-video",
        "--out",
        str(tmp_path / "run.mp4"),
    ]
    with pytest.raises(SystemExit) as refused:
        main(args + ["--bag-jpeg"])  # without --bag there is no bag to compress
    assert refused.value.code == 2 and "--bag-jpeg needs --bag" in capsys.readouterr().err
    assert main(args + ["--bag", str(tmp_path / "cli_bag"), "--bag-jpeg"]) == 0
    assert "bag: " in capsys.readouterr().out
    types, messages = _independent(tmp_path / "cli_bag")
    assert types["/camera/image_raw"] == "sensor_msgs/msg/CompressedImage"
    assert len(messages["/camera/image_raw"]) == len(messages["/odom"]) == 15
    assert main(args + ["--bag", str(tmp_path / "cli_bag")]) == 2
    assert "already exists" in capsys.readouterr().err


# --- detect-bag on bags written by other tools -------------------------------------------------
_HEADER_DEF = (
    "================================================================================\n"
    "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    "================================================================================\n"
    "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
)
_COMPRESSED_DEF = "std_msgs/Header header\nstring format\nuint8[] data\n" + _HEADER_DEF
_POINT_DEF = (
    "std_msgs/Header header\ngeometry_msgs/Point point\n"
    + _HEADER_DEF
    + "================================================================================\n"
    "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
)
NAMES = ("left", "no_ball", "near", "right")


def _mcap_bag(path, fmt, topic="/camera/image_raw"):
    """A bare .mcap written by mcap-ros2-support's writer: CompressedImage in ``fmt``."""
    extension = {"png": ".png", "jpeg": ".jpg"}[fmt]
    with open(path, "wb") as handle, McapRos2Writer(handle) as writer:
        schema = writer.register_msgdef("sensor_msgs/msg/CompressedImage", _COMPRESSED_DEF)
        for k, name in enumerate(NAMES):
            data = cv2.imencode(extension, images.load(name))[1].tobytes()
            header = {"stamp": {"sec": 100 + k, "nanosec": 5}, "frame_id": "camera"}
            writer.write_message(
                topic,
                schema,
                {"header": header, "format": fmt, "data": data},
                log_time=(100 + k) * 10**9 + 7,
            )
    return path


def _cdr_string(text, offset):
    """A CDR string at ``offset`` (4-aligned): length with the NUL, bytes, NUL; and the end."""
    data = text.encode() + b"\0"
    return struct.pack("<I", len(data)) + data, offset + 4 + len(data)


def _cdr_image(sec, nanosec, frame_id, encoding, pixels):
    """sensor_msgs/msg/Image as CDR (little-endian), packed by hand from the CDR rules."""
    body = struct.pack("<iI", sec, nanosec)
    chunk, offset = _cdr_string(frame_id, 8)
    body += chunk
    body += b"\0" * (-offset % 4)
    height, width = pixels.shape[:2]
    channels = 1 if pixels.ndim == 2 else 3
    body += struct.pack("<II", height, width)
    chunk, _ = _cdr_string(encoding, len(body))
    body += chunk + struct.pack("<B", 0)  # is_bigendian
    body += b"\0" * (-len(body) % 4)
    body += struct.pack("<I", width * channels)  # step
    data = pixels.tobytes()
    body += struct.pack("<I", len(data)) + data
    return b"\x00\x01\x00\x00" + body


def _humble_sqlite_bag(folder, encoding="rgb8", topic="/camera/image_raw"):
    """A rosbag2 folder as Humble's ``ros2 bag record`` writes it by default (sqlite3, v5)."""
    folder.mkdir()
    db = sqlite3.connect(folder / f"{folder.name}_0.db3")
    db.executescript("""
        CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
        INSERT INTO schema VALUES (3, 'humble');
        CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL,
                              metadata TEXT NOT NULL);
        CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                            serialization_format TEXT NOT NULL,
                            offered_qos_profiles TEXT NOT NULL);
        CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                              timestamp INTEGER NOT NULL, data BLOB NOT NULL);
    """)
    db.execute("INSERT INTO topics VALUES (1, ?, 'sensor_msgs/msg/Image', 'cdr', '')", (topic,))
    for k, name in enumerate(NAMES):
        bgr = images.load(name)
        pixels = {
            "rgb8": bgr[..., ::-1],
            "bgr8": bgr,
            "mono8": cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY),
        }[encoding]
        data = _cdr_image(200 + k, 0, "camera_optical", encoding, np.ascontiguousarray(pixels))
        db.execute("INSERT INTO messages VALUES (?, 1, ?, ?)", (k + 1, (200 + k) * 10**9 + 3, data))
    db.commit()
    db.close()
    metadata = {
        "rosbag2_bagfile_information": {
            "version": 5,
            "storage_identifier": "sqlite3",
            "duration": {"nanoseconds": 3 * 10**9},
            "starting_time": {"nanoseconds_since_epoch": 200 * 10**9 + 3},
            "message_count": len(NAMES),
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": topic,
                        "type": "sensor_msgs/msg/Image",
                        "serialization_format": "cdr",
                        "offered_qos_profiles": "",
                    },
                    "message_count": len(NAMES),
                }
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f"{folder.name}_0.db3"],
            "files": [
                {
                    "path": f"{folder.name}_0.db3",
                    "starting_time": {"nanoseconds_since_epoch": 200 * 10**9 + 3},
                    "duration": {"nanoseconds": 3 * 10**9},
                    "message_count": len(NAMES),
                }
            ],
        }
    }
    (folder / "metadata.yaml").write_text(yaml.safe_dump(metadata))
    return folder


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _check_rows(rows, stamps, exact=True):
    assert [int(r["stamp_ns"]) for r in rows] == stamps
    controller = PController()  # the article's, for a 640 px Q1 camera
    for row, name in zip(rows, NAMES):
        target = vision.find_target(images.load(name))
        truth = images.ground_truth(name)
        if target is None:
            assert (row["x"], row["y"], row["area"]) == ("", "", "")
            assert not truth.ball_visible
        else:
            tolerance = 0 if exact else 1.0
            assert abs(float(row["x"]) - target.x) <= tolerance
            assert abs(float(row["y"]) - target.y) <= tolerance
            assert abs(float(row["x"]) - truth.centroid_x) < 3
        command = controller(target)
        if exact or target is None:
            assert float(row["angular_z"]) == pytest.approx(command.angular_z)
            assert float(row["linear_x"]) == command.linear_x


def test_detect_bag_on_a_humble_sqlite3_bag_with_rgb8_images(tmp_path):
    bag = _humble_sqlite_bag(tmp_path / "recorded")
    result = bag_detections.detect_bag(bag)
    assert (result.csv, result.bag) == (
        tmp_path / "recorded_detections.csv",
        tmp_path / "recorded_detections",
    )
    assert (result.frames, result.found) == (4, 3)
    rows = _rows(result.csv)
    assert list(rows[0]) == list(bag_detections.CSV_COLUMNS)
    _check_rows(rows, [(200 + k) * 10**9 for k in range(4)])
    types, messages = _independent(result.bag)
    assert types == {
        "/target_position": "geometry_msgs/msg/PointStamped",
        "/cmd_vel": "geometry_msgs/msg/Twist",
    }
    points = messages["/target_position"]
    assert [_ns(m.header) for _, m in points] == [200 * 10**9, 202 * 10**9, 203 * 10**9]
    assert [log for log, _ in points] == [200 * 10**9 + 3, 202 * 10**9 + 3, 203 * 10**9 + 3]
    assert [m.point.x for _, m in points] == [float(r["x"]) for r in rows if r["x"]]
    assert len(messages["/cmd_vel"]) == 4


@pytest.mark.parametrize("fmt", ["png", "jpeg"])
def test_detect_bag_on_a_bare_mcap_of_compressed_images(tmp_path, fmt):
    bag = _mcap_bag(tmp_path / "phone.mcap", fmt, topic="/q1/camera/compressed")
    result = bag_detections.detect_bag(bag, topic="/q1/camera/compressed", out=tmp_path / "d.csv")
    assert (result.csv, result.bag, result.frames) == (tmp_path / "d.csv", tmp_path / "d", 4)
    _check_rows(_rows(result.csv), [(100 + k) * 10**9 + 5 for k in range(4)], exact=fmt == "png")


def test_detect_bag_uses_the_bags_camera_info_for_the_gain(written, tmp_path):
    result = bag_detections.detect_bag(written["folder"] / "raw", out=tmp_path / "sim.csv")
    assert result.intrinsics == written["intrinsics"]  # 320x240: kp = 0.02 rad/s per pixel
    rows = _rows(result.csv)
    episode = written["episode"]
    assert [float(r["angular_z"]) for r in rows] == list(episode.angular_z)
    assert [float(r["x"]) for r in rows if r["x"]] == list(episode.target_x[~episode.lost])


def test_detect_bag_accepts_any_detector(tmp_path):
    bag = _humble_sqlite_bag(tmp_path / "recorded", encoding="bgr8")
    centre = vision.Target(x=100.0, y=50.0, area=7.0)
    result = bag_detections.detect_bag(bag, detector=lambda bgr: centre, out=tmp_path / "c.csv")
    assert {(r["x"], r["area"]) for r in _rows(result.csv)} == {("100.0", "7.0")}
    with pytest.raises(TypeError, match="detector must return a Target"):
        bag_detections.detect_bag(bag, detector=lambda bgr: (1, 2), out=tmp_path / "e.csv")
    assert not (tmp_path / "e.csv").exists() and not (tmp_path / "e").exists()


def test_mono8_is_refused_clearly(tmp_path):
    bag = _humble_sqlite_bag(tmp_path / "grey", encoding="mono8")
    with pytest.raises(rosbag.BagError, match="'mono8' is single-channel.*bgr8 or rgb8"):
        bag_detections.detect_bag(bag)
    assert not (tmp_path / "grey_detections.csv").exists()


def test_bad_bags_get_clear_errors(tmp_path, written):
    bag = _humble_sqlite_bag(tmp_path / "recorded")
    with pytest.raises(
        rosbag.BagError,
        match="no topic '/camera/color'.*/camera/image_raw "
        r"\(sensor_msgs/msg/Image\)",
    ):
        bag_detections.detect_bag(bag, topic="/camera/color")
    with pytest.raises(rosbag.BagError, match="has type geometry_msgs/msg/Twist, expected"):
        bag_detections.detect_bag(
            written["folder"] / "raw", topic="/cmd_vel", out=tmp_path / "t.csv"
        )
    with pytest.raises(rosbag.BagError, match="does not exist"):
        bag_detections.detect_bag(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(rosbag.BagError, match="no metadata.yaml"):
        bag_detections.detect_bag(tmp_path / "empty")
    # Truncated files: half an MCAP, half a sqlite3 database.
    (mcap_file,) = glob.glob(str(written["folder"] / "jpeg" / "*.mcap"))
    with open(mcap_file, "rb") as handle:
        data = handle.read()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    with pytest.raises(rosbag.BagError, match="truncated"):
        bag_detections.detect_bag(tmp_path / "cut.mcap")
    cut = tmp_path / "cut_db"
    shutil.copytree(bag, cut)
    db = cut / "recorded_0.db3"
    db.write_bytes(db.read_bytes()[:4096])
    with pytest.raises(rosbag.BagError, match="truncated|damaged"):
        bag_detections.detect_bag(cut)
    with pytest.raises(ValueError, match=r"\.csv"):
        bag_detections.detect_bag(bag, out=tmp_path / "x.txt")


def test_detect_bag_command_line(tmp_path, capsys):
    from q1course.__main__ import main

    bag = _humble_sqlite_bag(tmp_path / "recorded")
    assert main(["detect-bag", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "4 images on /camera/image_raw, target found in 3" in out
    assert main(["detect-bag", str(bag)]) == 1  # the output bag exists now
    assert "already exists" in capsys.readouterr().err
    assert main(["detect-bag", str(bag), "--topic", "/nope", "--out", str(tmp_path / "n.csv")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("q1course detect-bag: error:") and "no topic '/nope'" in err
    assert json.dumps(rosbag.bag_topics(bag)) == json.dumps(
        {"/camera/image_raw": ["sensor_msgs/msg/Image", 4]}
    )
