"""Watching an episode: the frames :func:`q1course.loop.follow` records, their video (H.264
through imageio-ffmpeg's ffmpeg, no system ffmpeg), the episode's plot, and the
``q1course follow`` command that writes both.
"""

import argparse
import contextlib
import math
import sys
from pathlib import Path

import cv2
import numpy as np

from q1course import sim, vision
from q1course.controller import article_controller
from q1course.loop import follow

# --- recording ------------------------------------------------------------------------------
_TOP_VIEW_MAX = 640  # the largest top view World.render_top draws; larger ones are upscaled


class _TopView:
    """Draws the robot's and the ball's paths on the arena's top camera image."""

    def __init__(self, world, size):
        camera = world.model.camera("top")
        self.size = size
        self.height = float(world.data.cam_xpos[camera.id][2])
        self.origin = world.data.cam_xpos[camera.id][:2].copy()
        fovy = math.radians(float(world.model.cam_fovy[camera.id]))
        self.focal = (size / 2) / math.tan(fovy / 2)
        self.robot, self.ball = [], []

    def pixel(self, x, y, z=0.03):
        """Pixel (column, row) of the point ``(x, y, z)`` metres; image right = +x, up = +y."""
        scale = self.focal / (self.height - z)
        center = (self.size - 1) / 2
        return (
            int(round(center + scale * (x - self.origin[0]))),
            int(round(center - scale * (y - self.origin[1]))),
        )

    def draw(self, world):
        """The top view now, ``(size, size, 3)`` BGR, with the paths so far."""
        pose, ball = world.robot_pose(), world.ball_position()
        self.robot.append(self.pixel(pose.x, pose.y))
        self.ball.append(self.pixel(ball[0], ball[1]))
        canvas = world.render_top(min(self.size, _TOP_VIEW_MAX))
        if canvas.shape[0] != self.size:
            canvas = cv2.resize(canvas, (self.size, self.size), interpolation=cv2.INTER_LINEAR)
        thickness = max(1, self.size // 200)
        for path, colour in ((self.ball, (60, 60, 220)), (self.robot, (200, 120, 30))):
            if len(path) > 1:
                cv2.polylines(
                    canvas, [np.array(path, np.int32)], False, colour, thickness, cv2.LINE_AA
                )
        nose = self.pixel(pose.x + 0.2 * math.cos(pose.yaw), pose.y + 0.2 * math.sin(pose.yaw))
        cv2.line(canvas, self.robot[-1], nose, (0, 200, 0), thickness, cv2.LINE_AA)
        return canvas


def _camera_frame(image, target, size, t, twist):
    frame = vision.draw_target(image, target)
    width, height = size
    if frame.shape[:2] != (height, width):
        frame = cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)
    scale = width / 640
    cv2.putText(
        frame,
        f"t={t:4.1f}s v={twist.linear_x:.2f} w={twist.angular_z:+.2f}",
        (5, frame.shape[0] - 8),
        cv2.FONT_HERSHEY_SIMPLEX,
        max(0.8 * scale, 0.35),
        (255, 255, 255),
        1,
        cv2.LINE_AA,
    )
    return frame


class Recorder:
    """An ``on_frame`` callback for :func:`~q1course.loop.follow` that keeps video frames.

    Every ``every``-th frame it keeps the robot camera with the detection drawn, ``width``
    pixels wide (rounded down to even, as H.264 needs), and the top-down view with the paths,
    as high as the camera frame. ``follow(record=True)`` uses one.
    """

    def __init__(self, world, every=2, width=320):
        width -= width % 2
        height = int(round(world.height * width / world.width))
        self.size = (width, max(16, height - height % 2))
        self.world, self.every = world, every
        self.top = _TopView(world, self.size[1])
        self.camera_frames, self.top_frames, self.frame_times = [], [], []
        self.calls, self.start = 0, None

    def __call__(self, t, image, target, command):
        if self.start is None:
            self.start = t
        if self.calls % self.every == 0:
            self.camera_frames.append(
                _camera_frame(image, target, self.size, t - self.start, command)
            )
            self.top_frames.append(self.top.draw(self.world))
            self.frame_times.append(t)
        self.calls += 1

    def frames(self):
        """``camera_frames``, ``top_frames`` (uint8 BGR stacks) and ``frame_times`` (s)."""
        return {
            "camera_frames": np.stack(self.camera_frames),
            "top_frames": np.stack(self.top_frames),
            "frame_times": np.asarray(self.frame_times),
        }


# --- video, plot ------------------------------------------------------------------------------
def _mediapy():
    """mediapy with imageio-ffmpeg's ffmpeg binary (pip only: no system ffmpeg needed)."""
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    return mediapy


def _playback_fps(episode, fps):
    """``fps`` (frames/s) as a float; by default the recording rate (real time)."""
    if fps is None:
        times = episode.frame_times
        fps = (
            1 / float(np.mean(np.diff(times)))
            if times is not None and len(times) > 1
            else episode.camera_hz
        )
    return float(fps)


def write_video(episode, path, fps=None):
    """Write the episode's recorded frames as an H.264 MP4 (imageio-ffmpeg's ffmpeg).

    Parameters
    ----------
    episode : Episode
        Recorded with ``follow(..., record=True)``.
    path : str or Path
        Output file, e.g. ``"run.mp4"``.
    fps : float or None
        Playback rate in frames/s; default real time (the recording rate).

    Returns
    -------
    Path
    """
    frames = episode.video_frames()
    path = Path(path)
    _mediapy().write_video(path, frames, fps=_playback_fps(episode, fps))
    return path


def show_video(episode, fps=None, width=None):
    """Show the recorded frames in a notebook (mediapy, H.264 through imageio-ffmpeg's ffmpeg).

    ``fps`` is the playback rate in frames/s (default real time), ``width`` the displayed width
    in pixels (default the frames' own).
    """
    frames = episode.video_frames()
    _mediapy().show_video(frames, fps=_playback_fps(episode, fps), width=width)


def plot_episode(episode, figsize=(8, 6.5), dpi=80):
    """Distance, pixel error and commands against time, one panel each.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    t = episode.time - episode.time[0] if episode.frames else episode.time
    fig, (ax_d, ax_e, ax_c) = plt.subplots(3, 1, figsize=figsize, dpi=dpi, sharex=True)
    ax_d.plot(t, episode.distance, color="tab:blue")
    ax_d.axhline(episode.touch_distance, color="grey", ls=":", label="touching")
    if episode.reached:
        ax_d.axvline(
            episode.time_to_reach,
            color="tab:green",
            ls="--",
            label=f"reached {episode.time_to_reach:.1f} s",
        )
    ax_d.set_ylabel("distance (m)")
    ax_d.legend(loc="upper right")
    ax_e.plot(t, episode.pixel_error, ".", ms=2, color="tab:red", label="pixel error")
    if episode.frames_lost:
        lost = episode.lost
        ax_e.plot(t[lost], np.zeros(lost.sum()), "|", color="k", ms=6, label="target lost")
    ax_e.set_ylabel("error (px)")
    ax_e.legend(loc="upper right")
    ax_c.plot(t, episode.angular_z, color="tab:purple", label="angular_z (rad/s)")
    ax_c.plot(t, episode.linear_x, color="tab:orange", label="linear_x (m/s)")
    ax_c.set_ylabel("command")
    ax_c.set_xlabel("time (s)")
    ax_c.legend(loc="upper right")
    ax_d.set_title(
        f"{episode.scenario}, seed {episode.seed}, {episode.image_width}x{episode.image_height}, "
        f"latency {episode.latency_frames:g} frames"
    )
    fig.tight_layout()
    return fig


# --- command line ----------------------------------------------------------------------------
def _argument(convert, accept, expected):
    """An argparse type: ``convert`` the text, keep it if ``accept(value)``, else say what is
    expected."""

    def parse(text):
        try:
            value = convert(text)
        except ValueError:
            value = None
        if value is None or not accept(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


_arg_positive = _argument(float, lambda v: math.isfinite(v) and v > 0, "a number > 0")
_arg_count = _argument(int, lambda v: v >= 0, "a whole number >= 0")
_arg_latency = _argument(float, lambda v: math.isfinite(v) and v >= 0, "a number of frames >= 0")
_arg_pixels = _argument(int, lambda v: 16 <= v <= 4096, "a whole number of pixels in 16..4096")


def _parser():
    parser = argparse.ArgumentParser(
        prog="q1course follow",
        description="Run one episode of the closed loop (camera -> detector -> P controller -> "
        "wheels) in MuJoCo; write a video and a plot and print the summary.",
    )
    parser.add_argument(
        "--scenario",
        choices=sim.SCENARIOS,
        default="static",
        help="where the ball is (default static)",
    )
    parser.add_argument(
        "--seed", type=_arg_count, default=0, help="seed of the placement (default 0)"
    )
    parser.add_argument(
        "--duration", type=_arg_positive, default=20.0, help="simulated seconds (default 20)"
    )
    parser.add_argument(
        "--out",
        default="run.mp4",
        help="video file (.mp4); the plot goes next to it as .png (default run.mp4)",
    )
    parser.add_argument(
        "--width", type=_arg_pixels, default=640, help="camera image width in pixels (default 640)"
    )
    parser.add_argument(
        "--height",
        type=_arg_pixels,
        default=480,
        help="camera image height in pixels (default 480)",
    )
    parser.add_argument(
        "--camera-hz", type=_arg_positive, default=30.0, help="frames per second (default 30)"
    )
    parser.add_argument(
        "--latency-frames",
        type=_arg_latency,
        default=0.0,
        help="command latency in frames, fractions allowed (default 0)",
    )
    parser.add_argument(
        "--kp",
        type=_arg_positive,
        default=None,
        help="steering gain in rad/s per pixel "
        "(default the article's 0.01 at 640 px, scaled to --width)",
    )
    parser.add_argument(
        "--stop-area",
        type=_arg_positive,
        default=None,
        help="stop driving when the blob is this many pixels (default never, like the article)",
    )
    parser.add_argument(
        "--on-lost",
        choices=("search", "stop"),
        default=None,
        help="what to do without a target (default search)",
    )
    parser.add_argument(
        "--params",
        default=None,
        metavar="FILE",
        help="a ROS 2 parameters file (like q1course/assets/config/"
        "q1_follower.yaml): detector, controller and safety layer from it; "
        "--kp, --stop-area and --on-lost override it",
    )
    parser.add_argument(
        "--fps", type=_arg_positive, default=15.0, help="video frames per second (default 15)"
    )
    parser.add_argument(
        "--no-video", action="store_true", help="skip the video (faster); still writes the plot"
    )
    parser.add_argument(
        "--bag",
        default=None,
        help="also write the episode as a ROS 2 bag (MCAP) in this new folder",
    )
    parser.add_argument(
        "--bag-jpeg",
        action="store_true",
        help="with --bag: camera images as CompressedImage (JPEG) instead of raw bgr8",
    )
    return parser


def _stages_from(args, parser):
    """Detector, controller and safety layer from ``--params`` (None after printing an error)."""
    from q1course import params

    try:
        loaded = params.load(args.params)
        given = (("kp", args.kp), ("stop_area", args.stop_area), ("on_lost", args.on_lost))
        overrides = {key: value for key, value in given if value is not None}
        if overrides:
            loaded = loaded.replace("simple_controller", **overrides)
    except (params.ParameterError, FileNotFoundError) as error:
        parser.print_usage(sys.stderr)
        print(f"q1course follow: error: --params: {error}", file=sys.stderr)
        return None
    width = loaded.simple_controller["image_width"]
    if width != args.width:
        parser.print_usage(sys.stderr)
        print(
            f"q1course follow: error: --params: simple_controller.image_width is {width} px but "
            f"--width is {args.width}: give --width {width} or a file for this camera",
            file=sys.stderr,
        )
        return None
    return {
        "detector": loaded.detector(),
        "controller": loaded.controller(),
        "safety": loaded.safety(),
    }


def main(argv=None):
    """``q1course follow``: run one episode, write ``--out`` (video) and its ``.png`` plot, print
    the summary.

    Returns the exit status (0 on success, 2 for bad arguments).
    """
    parser = _parser()
    try:
        args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    except SystemExit as exit_:  # argparse has printed its message (or --help)
        return int(exit_.code or 0)
    out = Path(args.out)
    if out.suffix.lower() != ".mp4":
        parser.print_usage(sys.stderr)
        print(
            f"q1course follow: error: --out must name an .mp4 file, got {args.out!r}",
            file=sys.stderr,
        )
        return 2
    if not out.parent.is_dir():
        parser.print_usage(sys.stderr)
        print(
            f"q1course follow: error: --out's folder {str(out.parent)!r} does not exist",
            file=sys.stderr,
        )
        return 2
    stages = {}
    if args.params is not None:
        stages = _stages_from(args, parser)
        if stages is None:
            return 2
    if args.bag_jpeg and args.bag is None:
        parser.error("--bag-jpeg needs --bag DIR (it chooses how the bag stores images)")
    bag_path = None if args.bag is None else Path(args.bag)
    if bag_path is not None and (bag_path.exists() or not bag_path.parent.is_dir()):
        parser.print_usage(sys.stderr)
        problem = "already exists" if bag_path.exists() else "has no parent folder"
        print(
            f"q1course follow: error: --bag {args.bag!r} {problem} (it must be a new folder)",
            file=sys.stderr,
        )
        return 2
    with sim.World(
        seed=args.seed, scenario=args.scenario, width=args.width, height=args.height
    ) as world:
        overrides = {} if args.kp is None else {"kp": args.kp}
        controller = stages.pop("controller", None) or article_controller(
            world.intrinsics,
            on_lost=args.on_lost or "search",
            stop_area=args.stop_area,
            **overrides,
        )
        bag = None
        if bag_path is not None:
            from q1course.rosbag import EpisodeBag

            bag = EpisodeBag(bag_path, world, compressed=args.bag_jpeg)
        with bag if bag is not None else contextlib.nullcontext():  # a failed run leaves no bag
            episode = follow(
                world,
                controller=controller,
                duration=args.duration,
                camera_hz=args.camera_hz,
                latency_frames=args.latency_frames,
                record=not args.no_video,
                record_fps=min(args.fps, args.camera_hz),
                progress=True,
                on_frame=None if bag is None else bag.on_frame,
                **stages,
            )
            counts = bag.finish(episode) if bag is not None else {}
    print(episode.summary_text())
    if bag is not None:
        print(f"bag: {bag_path} ({sum(counts.values())} messages on {len(counts)} topics)")
    if not args.no_video:
        write_video(episode, out)
        print(f"video: {out}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plot_episode(episode)
    plot_path = out.with_suffix(".png")
    fig.savefig(plot_path)
    plt.close(fig)
    print(f"plot: {plot_path}")
    seconds = sum(episode.stage_seconds.values())
    print(
        f"wall time {seconds:.1f} s for {episode.duration:.1f} simulated s "
        f"({episode.duration / seconds:.1f}x real time)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
