"""``utmr bench [SCAN]``: per-stage and total median time of the processing chain per frame.

Single-threaded (``cv2.setNumThreads(1)``), no cache (every stage runs on every frame), on the
built-in phantom by default or on a scan. The first run is a warm-up and is not counted. Times
are wall-clock, or with ``--cpu`` the thread's CPU time (steadier when other processes share
the machine). Before each run a fixed yardstick (:func:`yardstick_ms`) is timed the same way,
followed by one untimed frame (so the yardstick's buffers do not slow the first timed one), and
the total is also given in yardsticks: a figure that stays comparable between a busy and a
quiet hour of a shared machine.
"""

from __future__ import annotations

import argparse

HELP = "time the processing chain per stage, single-threaded, on the built-in phantom or a scan"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", metavar="SCAN", nargs="?", help="DICOM folder, multi-frame file or PNG folder "
                        "(default: the built-in phantom)")
    parser.add_argument("--params", metavar="PARAMS.json", help="preset (default: data/presets/phantom.json)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="STAGE.NAME=VALUE",
                        help="override one parameter (repeatable)")
    parser.add_argument("--scenario", default="good_contrast", help="phantom scenario (default good_contrast)")
    parser.add_argument("--frames", type=int, default=40, metavar="N", help="use at most N frames (default 40)")
    parser.add_argument("--repeat", type=int, default=5, metavar="R", help="runs over the frames (default 5)")
    parser.add_argument("--seed", metavar="X,Y", help="flood-fill seed in pixels (default: preset, else automatic)")
    parser.add_argument("--render", action="store_true",
                        help="also time drawing every display image (the workbench's stage viewer)")
    parser.add_argument("--cpu", action="store_true",
                        help="time the thread's CPU time instead of wall-clock time (steadier on a shared machine)")


YARDSTICK_SHAPE = (320, 320)
YARDSTICK_REPEATS = 20


def yardstick_ms(clock) -> float:
    """Median time (ms, by ``clock``) of a fixed piece of work like the chain's: the forward
    and inverse DFT of a 320 x 320 float32 image and its Gaussian blur (sigma 2 px), over
    :data:`YARDSTICK_REPEATS` repeats, single-threaded as the caller set OpenCV."""
    import cv2
    import numpy as np

    image = np.random.default_rng(0).random(YARDSTICK_SHAPE, dtype=np.float32)
    times = []
    for _ in range(YARDSTICK_REPEATS):
        t0 = clock()
        cv2.idft(cv2.dft(image, flags=cv2.DFT_COMPLEX_OUTPUT), flags=cv2.DFT_SCALE | cv2.DFT_REAL_OUTPUT)
        cv2.GaussianBlur(image, (0, 0), 2.0)
        times.append((clock() - t0) * 1000.0)
    return float(np.median(times))


def _stats(values) -> str:
    import numpy as np

    a = np.asarray(values, float)
    return f"{np.median(a):9.3f} {np.percentile(a, 90):9.3f}"


def run(args: argparse.Namespace) -> int:
    import time

    import cv2
    import numpy as np

    from utmr.commands.detect import parse_seed
    from utmr.errors import UtmrError
    from utmr.pipeline.chain import Chain
    from utmr.pipeline.params import apply_overrides, load_preset
    from utmr.pipeline.result import IMAGE_NAMES
    from utmr.pipeline.schema import STAGE_NAMES
    from utmr.resources import preset_path

    if args.frames < 1 or args.repeat < 1:
        raise UtmrError("--frames and --repeat must be at least 1")
    cv2.setNumThreads(1)
    params = apply_overrides(load_preset(args.params or preset_path("phantom")), args.overrides)
    if args.scan is None:
        from utmr.phantom import generate_phantom

        scan = generate_phantom(args.scenario, n_frames=args.frames).to_scan()
        what = f"built-in phantom, scenario {args.scenario}"
    else:
        from utmr.scan import read_scan

        scan = read_scan(args.scan)
        what = str(args.scan)
    n = min(args.frames, scan.n_frames)
    frames = [scan.display(i) for i in range(n)]
    seed = None if args.seed is None else parse_seed(args.seed)
    clock = time.thread_time if args.cpu else time.perf_counter
    chain = Chain(params, cache=False, clock=clock)
    chain.run(frames[0], spacing_mm=scan.pixel_spacing_mm, seed_xy=seed)
    per_stage = {name: [] for name in STAGE_NAMES}
    totals, renders, yardsticks = [], [], []
    for _ in range(args.repeat):
        yardsticks.append(yardstick_ms(clock))
        chain.run(frames[0], spacing_mm=scan.pixel_spacing_mm, seed_xy=seed)  # untimed: caches back
        result = None
        for index, frame in enumerate(frames):
            result = chain.run(frame, spacing_mm=scan.pixel_spacing_mm, seed_xy=seed, frame_index=index,
                               previous=None if result is None else result.track)
            for name, ms in result.timings_ms.items():
                per_stage[name].append(ms)
            totals.append(result.total_ms)
            if args.render:
                t0 = clock()
                for name in IMAGE_NAMES:
                    result.images[name]
                renders.append((clock() - t0) * 1000.0)
    rows, cols = scan.shape
    print(f"utmr bench: {what}; {n} frames of {cols} x {rows} px x {args.repeat} runs; 1 thread; "
          f"{'thread CPU' if args.cpu else 'wall-clock'} time; preset {args.params or preset_path('phantom')}")
    print(f"{'stage':<14}{'on':>4} {'median ms':>9} {'p90 ms':>9}")
    for name in STAGE_NAMES:
        print(f"{name:<14}{'yes' if params.enabled(name) else 'no':>4} {_stats(per_stage[name])}")
    print(f"{'sum of stages':<18} {float(sum(np.median(v) for v in per_stage.values())):9.3f}")
    print(f"{'total per frame':<18} {_stats(totals)}")
    yardstick = float(np.median(yardsticks))
    print(f"{'yardstick':<18} {yardstick:9.3f}  (320 x 320 DFT + inverse + Gaussian blur, before each run)")
    print(f"{'total / yardstick':<18} {float(np.median(totals)) / yardstick:9.2f}")
    if renders:
        print(f"{'display images':<18} {_stats(renders)}")
    return 0
