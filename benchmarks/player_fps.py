"""How fast the workbench's player really is, with every stage of the chain on.

Opens the real main window offscreen, loads a scan with its shipped preset (``kcl`` for the shared
series, ``phantom`` for the phantom; ``--preset`` for another), switches every stage on (the
second pass with its filter too; a template is cut from the scan if the preset has none), shows
the final overlay and measures:

- sustained fps: the player plays at 8x of 120 fps (far more than it can show), in "skip frames"
  and in "show every frame" mode; the rate is the median of the frames presented per second
  over one-second windows;
- re-render latency: with the player paused, a slider of the first stage (so every stage re-runs)
  is moved and the time until the processed view is redrawn is taken, 30 times;
- the chain alone on the same frames (no GUI), for comparison.

Usage: ``python benchmarks/player_fps.py [SCAN] [--preset FILE] [--phantom] [--seconds 6]``
(default: the shared real series ../shared/data/kcl_tse_wire if present, else the built-in
phantom). Prints medians.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np  # noqa: E402
from PyQt5.QtWidgets import QApplication  # noqa: E402

from utmr.gui.main_window import MainWindow  # noqa: E402
from utmr.gui.settings import Settings  # noqa: E402
from utmr.pipeline.chain import Chain  # noqa: E402
from utmr.pipeline.params import Params, load_preset  # noqa: E402
from utmr.pipeline.schema import SCHEMA  # noqa: E402
from utmr.resources import preset_path  # noqa: E402
from utmr.scan import read_scan  # noqa: E402

SHARED = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "kcl_tse_wire"


def every_stage_on(params: Params) -> Params:
    changes = {f"{s.name}.enabled": True for s in SCHEMA if s.can_disable}
    changes["second_pass.filter"] = True
    return params.replace(changes)


def pump(app: QApplication, seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        app.processEvents()
        time.sleep(0.0005)


def wait_idle(app: QApplication, player, timeout: float = 30.0) -> None:
    end = time.perf_counter() + timeout
    while not player.live.idle() and time.perf_counter() < end:
        app.processEvents()
        time.sleep(0.0005)
    app.processEvents()


def dark_spot(scan, params: Params) -> tuple[float, float]:
    """A blob candidate of frame 0 (a marker-like void) to cut the template at, or the centre."""
    result = Chain(params).run(scan.display(0), spacing_mm=scan.pixel_spacing_mm)
    if len(result.blob_candidates):
        best = int(np.argmax(result.blob_candidates.score))
        return tuple(float(v) for v in result.blob_candidates.xy[best])
    rows, cols = scan.shape
    return (cols - 1) / 2.0, (rows - 1) / 2.0


def sustained_fps(app, player, seconds: float, every_frame: bool) -> tuple[float, int]:
    player.everyFrameCheck.setChecked(every_frame)
    stamps: list[float] = []
    player.rendered.connect(lambda _frame: stamps.append(time.perf_counter()))
    player.play()
    pump(app, seconds)
    player.pause()
    wait_idle(app, player)
    player.rendered.disconnect()
    per_second = []
    start = stamps[0] if stamps else 0.0
    for k in range(int(seconds)):
        lo, hi = start + k, start + k + 1
        per_second.append(sum(lo <= t < hi for t in stamps))
    full = per_second[:-1] if len(per_second) > 1 else per_second
    return float(statistics.median(full)) if full else 0.0, len(stamps)


def rerender_latency(app, player, repeats: int = 30) -> list[float]:
    slider = player.panel.editors["slicing.offset"].slider
    latencies = []
    for i in range(repeats):
        wait_idle(app, player)
        done: list[float] = []
        player.rendered.connect(lambda _frame: done.append(time.perf_counter()))
        t0 = time.perf_counter()
        slider.setValue(5 if i % 2 == 0 else 0)
        while not done and time.perf_counter() - t0 < 5.0:
            app.processEvents()
            time.sleep(0.0002)
        player.rendered.disconnect()
        latencies.append((done[0] - t0) * 1000.0 if done else float("inf"))
    return latencies


def chain_only_ms(scan, params: Params, n: int = 30) -> float:
    chain = Chain(params, cache=False)
    times = []
    result = None
    for i in range(min(n, scan.n_frames)):  # in order, each with the last one's track
        t0 = time.perf_counter()
        result = chain.run(scan.display(i), spacing_mm=scan.pixel_spacing_mm, frame_index=i,
                           previous=None if result is None else result.track)
        result.images["input"]
        times.append((time.perf_counter() - t0) * 1000.0)
    return float(statistics.median(times))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scan", nargs="?", help="scan to play (default: the shared real series, else the phantom)")
    parser.add_argument("--seconds", type=float, default=6.0, help="playing time per mode (s)")
    parser.add_argument("--preset", help="preset to start from (default: kcl or phantom, as shipped)")
    parser.add_argument("--phantom", action="store_true", help="play the built-in phantom")
    args = parser.parse_args(argv)
    if args.scan:
        scan, preset = read_scan(args.scan), None
    elif SHARED.is_dir() and not args.phantom:
        scan, preset = read_scan(SHARED), preset_path("kcl")
    else:
        from utmr.gui.app import phantom_scan

        scan, preset = phantom_scan(), preset_path("phantom")
    preset = Path(args.preset) if args.preset else preset

    app = QApplication.instance() or QApplication(sys.argv[:1])
    folder = tempfile.mkdtemp(prefix="utmr-bench-")
    window = MainWindow(settings=Settings.at_file(Path(folder) / "settings.ini"))
    window.resize(1500, 950)
    window.show()
    player = window.page("player")
    if preset is not None and preset.is_file():
        player.apply_preset(load_preset(preset), preset, preset.stem)
    params = every_stage_on(window.session.params)
    window.session.set_params(params)
    window.session.set_scan(scan)
    wait_idle(app, player)
    if not params.get("templates.templates"):
        x, y = dark_spot(scan, params)
        player.cut_template_box(x - 4.5, y - 4.5, x + 4.5, y + 4.5)
    wait_idle(app, player)
    params = window.session.params
    player.set_stage("overlay")
    player.speedCombo.setCurrentIndex(player.speedCombo.count() - 1)
    player.baseFpsSpin.setValue(120.0)
    wait_idle(app, player)
    off = [s for s in SCHEMA if s.can_disable and not params.enabled(s.name)]
    templates = len(params.get("templates.templates"))

    print(f"scan: {scan.name} ({scan.n_frames} frames, {scan.image_size[0]} x {scan.image_size[1]} px); "
          f"preset: {window.session.preset_name}")
    print(f"stages on: {sum(params.enabled(s.name) for s in SCHEMA)} of {len(SCHEMA)}"
          f"{' (off: ' + ', '.join(s.name for s in off) + ')' if off else ''}; templates: {templates}; "
          f"view: final overlay")
    print(f"chain alone (no GUI, no cache): median {chain_only_ms(scan, params):.1f} ms per frame")
    skip_fps, skip_n = sustained_fps(app, player, args.seconds, every_frame=False)
    print(f"player, skip frames to hold the rate: median {skip_fps:.1f} fps presented ({skip_n} frames in "
          f"{args.seconds:g} s)")
    every_fps, every_n = sustained_fps(app, player, args.seconds, every_frame=True)
    print(f"player, show every frame:             median {every_fps:.1f} fps presented ({every_n} frames in "
          f"{args.seconds:g} s)")
    latencies = rerender_latency(app, player)
    print(f"re-render after a slicing-offset change (every stage re-runs), paused: median "
          f"{statistics.median(latencies):.1f} ms, max {max(latencies):.1f} ms over {len(latencies)} changes")
    window.session.load_params(window.session.params, None, "benchmark")
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
