"""What does the learned detector cost per 640x480 frame, next to the article's, in one run?

Prints median milliseconds per frame (wall clock, and this process's CPU time, which is what the
frame costs when the machine is shared: the wall clock then also counts other processes' turns)
for, on the same randomised 640x480 frames:

1. the article's detector (``vision.find_target``);
2. the learned detector (``learned.load_detector().find_target``) with onnxruntime on 1 and on 2
   threads, and its parts: the features, the network alone;
3. what smaller working images buy: the features and the network at other working widths, and the
   per-pixel cost against the 640x480 budget of 33 ms (30 Hz).

Calls alternate between the detectors so machine load hits both alike. Nothing is asserted.
Run: ``.venv/bin/python benchmarks/bench_learned.py`` (``--quick`` for fewer repetitions).
"""

import argparse
import statistics
import time

from q1course import data, learned, vision


def _time(fn, frames, repeats):
    wall, cpu = [], []
    for _ in range(repeats):
        for frame in frames:
            w, c = time.perf_counter(), time.process_time()
            fn(frame.bgr)
            wall.append(time.perf_counter() - w)
            cpu.append(time.process_time() - c)
    return 1e3 * statistics.median(wall), 1e3 * statistics.mean(cpu)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    repeats = 2 if args.quick else 5
    frames = list(data.frames(8, seed=7, splits="test"))
    one, two = learned.load_detector(threads=1), learned.load_detector(threads=2)
    rows = []
    names = [
        ("article find_target", vision.find_target),
        ("learned find_target, 1 thread", one),
        ("learned find_target, 2 threads", two),
        ("learned features only", learned.features),
    ]
    for _, fn in names:  # warm-up
        fn(frames[0].bgr)
    results = {name: ([], []) for name, _ in names}
    for _ in range(repeats):  # interleaved: load hits every detector alike
        for name, fn in names:
            wall, cpu = _time(fn, frames, 1)
            results[name][0].append(wall)
            results[name][1].append(cpu)
    for name, (wall, cpu) in results.items():
        rows.append((name, statistics.median(wall), statistics.median(cpu)))
    feats = learned.features(frames[0].bgr)
    session, input_name, output = one._session, one._input, one._output
    wall, cpu = _time(lambda _: session.run([output], {input_name: feats}), frames, repeats)
    rows.append((f"network alone, {feats.shape[0]} pixels x {feats.shape[1]} features", wall, cpu))
    print("Per 640x480 frame (median ms; CPU = this process's time)")
    for name, wall, cpu in rows:
        print(f"  {name:52s} wall {wall:7.2f}   CPU {cpu:7.2f}")
    print(f"\nmodel file: {learned.MODEL_PATH.stat().st_size / 1e3:.1f} kB; budget 33 ms (30 Hz)")

    print("\nWhat the working width buys (features + network, 1 thread):")
    saved = learned.WORK_WIDTH
    try:
        for width in (160, 240, 320, 640):
            learned.WORK_WIDTH = width
            wall, cpu = _time(one.probability, frames, max(1, repeats // 2))
            pixels = width * width * 3 // 4
            print(
                f"  width {width:3d} ({pixels:6d} px): wall {wall:7.2f} ms  CPU {cpu:7.2f} ms  "
                f"= {1e6 * cpu / 1e3 / pixels:5.2f} us CPU per pixel"
            )
    finally:
        learned.WORK_WIDTH = saved
    print(
        "  A 256^3 lookup table (16.8 MB of uint8) would replace the network for a classifier "
        "of colour alone;\n  this one also sees the image's mean colour and each pixel's "
        "neighbourhood, which a table cannot."
    )


if __name__ == "__main__":
    main()
