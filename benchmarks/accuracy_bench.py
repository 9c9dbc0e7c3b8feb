"""Accuracy of the processing chain with a preset on the built-in phantom, and a look at the real series.

Phantom: for each scenario (and each phantom seed asked for), the chain runs over every frame
with the preset (default ``data/presets/phantom.json``), detections are matched one-to-one to
the truth within the cutoff (5 mm) by :func:`utmr.compare.scoring.score_run`, and the table
gives recall, precision, F1, the mean localisation error of the matched pairs (mm), the false
detections and how many of them lie within 2 mm of one of the phantom's static artefacts' dark
voids (``artefact_reach_mm`` in the truth file), the mean absolute error of the chain's wall
distance at the truth's markers (mm, against the truth's exact ``wall_distance_mm``) and the
fraction of the frames showing the tip marker whose chain tip lies within 5 mm of it.
With several seeds, the last rows give the median over seeds per scenario.

``--overlays K`` writes, per scenario and seed, the K frames with the most errors to
``--out`` (``bench-output/``): the frame around the vessel, magnified, with the chain's vessel
mask outline (blue), the truth markers (green circles), the markers hidden from the truth
(yellow dots), the reach of each static artefact's void (magenta circle), the detections (red
crosses) and each matched pair joined.

``--breakdown`` adds, per scenario over the seeds, the matched pairs' mean error, bias (detection
minus truth, mm) and the misses by marker kind (the tip marker, the short ones) and, for the
short markers, by the truth's distance to the wall (0-1.5, 1.5-3, 3-6 and beyond 6 mm).

``--kcl`` runs the kcl preset over the real series (``../shared/data/kcl_tse_wire``), prints how
many markers each frame gave, scores them against a reference (below) and writes contact sheets
of the lower aorta of each frame with its detections: ``kcl_early_NN.png`` (frames 0-30, eight
per sheet, from frame NN) and ``kcl_late_NN.png`` (frames 50-99, half size, 25 per sheet). The
reference, written to ``kcl_reference_truth.json``, locates the voids the wire adds to each frame
by background subtraction: the frame minus the median of frames 60-99 (the wire has left),
minima of a difference of Gaussians (1 and 3 px) darker than 15 gray levels, in the lower aorta
(x 110-210, y 125-270 px). It uses what the chain never sees (later frames) and is only a check
of where markers are, confirmed by eye on the contact sheets.

``--write-templates`` (re)writes the marker templates of ``data/presets/phantom_templates.json``
(``data/templates/phantom_<scenario>_<short|tip>.png``): per scenario and marker kind, the mean
of the 7 x 7 px patches of the display frames (seed 0) centred on the truth's markers that are
at least 3 mm from the wall, as a user would cut templates where they see markers.

Run: ``python benchmarks/accuracy_bench.py [--preset P] [--seeds 0,1,2] [--frames N]
[--overlays K] [--breakdown] [--kcl] [--out DIR] [--write-templates]``
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import cv2
import numpy as np

from utmr.atomic import atomic_write_bytes
from utmr.compare.scoring import score_run
from utmr.phantom import SCENARIOS, generate_phantom
from utmr.pipeline import Chain, detect_scan, load_preset
from utmr.resources import PROJECT_ROOT, preset_path

KCL = PROJECT_ROOT.parent / "shared" / "data" / "kcl_tse_wire"
CUTOFF_MM = 5.0
ARTEFACT_NEAR_MM = 2.0
ZOOM = 4


def _distances_mm(a: np.ndarray, b: np.ndarray, spacing) -> np.ndarray:
    sy, sx = spacing
    d = a[:, None, :] - b[None, :, :]
    return np.hypot(d[..., 0] * sx, d[..., 1] * sy)


def on_artefacts(score, detections, truth) -> int:
    """False detections within :data:`ARTEFACT_NEAR_MM` of a static artefact's dark void."""
    artefacts_xy = np.asarray(truth.extra["artefacts"], float).reshape(-1, 2)
    reach = np.asarray(truth.extra["artefact_reach_mm"], float)
    if len(artefacts_xy) == 0:
        return 0
    count = 0
    for frame_score, found in zip(score.frames, detections.frames):
        wrong = found.points[frame_score.match.incorrect]
        if len(wrong):
            near = _distances_mm(wrong, artefacts_xy, truth.pixel_spacing_mm) <= reach + ARTEFACT_NEAR_MM
            count += int(near.any(axis=1).sum())
    return count


def wall_and_tip(truth, detections) -> tuple[float, float]:
    """The mean absolute error (mm) of the chain's wall distance at the truth's visible markers
    (the spline sample nearest each marker within 1 px; markers whose sample reached no wall
    are left out), and the fraction of the frames that show the tip marker in which the
    chain's tip lies within :data:`CUTOFF_MM` of it."""
    sy, sx = truth.pixel_spacing_mm
    errors, right, shown = [], 0, 0
    for t, d in zip(truth.frames, detections.frames):
        spline = np.asarray(d.extra.get("spline") or [], float).reshape(-1, 2)
        walls = np.array([np.nan if v is None else v for v in d.extra.get("wall_distance_mm") or []], float)
        if len(t.points) and len(spline) and len(walls) == len(spline):
            gaps = _distances_mm(t.points, spline, (1.0, 1.0))
            nearest = gaps.argmin(axis=1)
            close = gaps[np.arange(len(t.points)), nearest] <= 1.0
            measured = walls[nearest[close]]
            truth_mm = np.asarray(t.extra["wall_distance_mm"], float)[close]
            errors.extend(np.abs(measured - truth_mm)[np.isfinite(measured)])
        if len(t.points) and t.extra["marker_index"][0] == 0:
            shown += 1
            tip = d.extra.get("tip")
            right += tip is not None and float(np.hypot((tip[0] - t.points[0][0]) * sx,
                                                        (tip[1] - t.points[0][1]) * sy)) <= CUTOFF_MM
    return (float(np.mean(errors)) if errors else float("nan")), (right / shown if shown else float("nan"))


def _save_png(path: Path, rgb: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError(f"{path}: could not encode PNG")
    atomic_write_bytes(path, buf.tobytes())


def _magnified(image_u8: np.ndarray, box) -> np.ndarray:
    x0, y0, x1, y1 = box
    crop = image_u8[y0:y1, x0:x1]
    big = cv2.resize(crop, (crop.shape[1] * ZOOM, crop.shape[0] * ZOOM), interpolation=cv2.INTER_NEAREST)
    return cv2.cvtColor(big, cv2.COLOR_GRAY2RGB)


def _to_big(xy, box) -> tuple[int, int]:
    return (int(round((xy[0] - box[0] + 0.5) * ZOOM - 0.5)), int(round((xy[1] - box[1] + 0.5) * ZOOM - 0.5)))


def _draw_cross(rgb, xy, box, color) -> None:
    cx, cy = _to_big(xy, box)
    cv2.line(rgb, (cx - 5, cy - 5), (cx + 5, cy + 5), color, 1, cv2.LINE_AA)
    cv2.line(rgb, (cx - 5, cy + 5), (cx + 5, cy - 5), color, 1, cv2.LINE_AA)


def overlay(image_u8, box, *, mask=None, truth_xy=(), hidden_xy=(), artefacts_xy=(), artefact_radius_px=(),
            detections_xy=(), pairs=(), title="") -> np.ndarray:
    """RGB picture of ``image_u8`` inside ``box`` (x0, y0, x1, y1) magnified :data:`ZOOM` times."""
    rgb = _magnified(image_u8, box)
    if mask is not None:
        big = cv2.resize(mask[box[1]:box[3], box[0]:box[2]].astype(np.uint8), (rgb.shape[1], rgb.shape[0]),
                         interpolation=cv2.INTER_NEAREST)
        contours, _ = cv2.findContours(big, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(rgb, contours, -1, (60, 120, 255), 1)
    for xy, radius in zip(artefacts_xy, artefact_radius_px):
        cv2.circle(rgb, _to_big(xy, box), int(round(max(radius, 1.0) * ZOOM)), (255, 0, 255), 1, cv2.LINE_AA)
    for xy in hidden_xy:
        cv2.circle(rgb, _to_big(xy, box), 2, (255, 220, 0), -1)
    for xy in truth_xy:
        cv2.circle(rgb, _to_big(xy, box), 3 * ZOOM, (0, 220, 0), 1, cv2.LINE_AA)
    for a, b in pairs:
        cv2.line(rgb, _to_big(a, box), _to_big(b, box), (255, 255, 0), 1, cv2.LINE_AA)
    for xy in detections_xy:
        _draw_cross(rgb, xy, box, (255, 40, 40))
    if title:
        cv2.putText(rgb, title, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return rgb


def write_overlays(phantom, params, score, detections, count: int, out_dir: Path) -> list[Path]:
    """The ``count`` frames of ``phantom`` with the most misses and false detections, as PNGs."""
    scan = phantom.to_scan()
    truth = phantom.truth_points()
    artefacts = np.asarray(truth.extra["artefacts"], float).reshape(-1, 2)
    errors = np.array([f.n_missed + f.n_incorrect for f in score.frames])
    order = np.argsort(-errors, kind="stable")[:count]
    ys, xs = np.nonzero(phantom.lumen_mask)
    rows, cols = phantom.lumen_mask.shape
    box = (max(int(xs.min()) - 6, 0), 0, min(int(xs.max()) + 7, cols), rows)
    chain = Chain(params, cache=False)
    written = []
    for index in order:
        if errors[index] == 0:
            break
        frame_score = score.frames[index]
        result = chain.run(scan.display(int(index)), spacing_mm=scan.pixel_spacing_mm, frame_index=int(index))
        t = phantom.truth[int(index)]
        found = detections.frames[int(index)].points
        pairs = [(t.markers_xy[i], found[j]) for i, j in zip(frame_score.match.truth_index,
                                                            frame_score.match.detection_index)]
        title = (f"{phantom.config.scenario} seed {phantom.config.seed} frame {index}: "
                 f"{frame_score.n_missed} missed, {frame_score.n_incorrect} false")
        radius = phantom.artefact_reach_mm / min(phantom.pixel_spacing_mm)
        rgb = overlay(scan.display(int(index)), box, mask=result.mask, truth_xy=t.markers_xy, hidden_xy=t.hidden_xy,
                      artefacts_xy=artefacts, artefact_radius_px=radius, detections_xy=found, pairs=pairs,
                      title=title)
        path = out_dir / f"accuracy_{phantom.config.scenario}_seed{phantom.config.seed}_f{int(index):02d}.png"
        _save_png(path, rgb)
        written.append(path)
    return written


WALL_BANDS_MM = ((0.0, 1.5), (1.5, 3.0), (3.0, 6.0), (6.0, np.inf))


def breakdown_rows(score, truth) -> list[tuple[bool, float, float, float, float]]:
    """Per truth marker of the scored frames: (is the tip marker, wall distance mm, error mm or
    NaN when missed, dx mm, dy mm)."""
    rows = []
    frames = {f.frame: f for f in truth.frames}
    for frame_score in score.frames:
        tf = frames[frame_score.frame]
        tip = np.asarray(tf.extra["marker_index"]) == 0
        wall = np.asarray(tf.extra["wall_distance_mm"], float)
        m = frame_score.match
        for i, e, dx, dy in zip(m.truth_index, m.error_mm, m.dx_mm, m.dy_mm):
            rows.append((bool(tip[i]), float(wall[i]), float(e), float(dx), float(dy)))
        for i in m.missed:
            rows.append((bool(tip[i]), float(wall[i]), np.nan, np.nan, np.nan))
    return rows


def print_breakdown(scenario: str, rows) -> None:
    """The matched pairs' mean error and bias and the misses, by marker kind and wall band."""
    a = np.array(rows, float).reshape(-1, 5)
    groups = [("tip marker", a[:, 0] == 1), ("short markers", a[:, 0] == 0)]
    groups += [(f"short, wall {lo:g}-{hi:g} mm" if np.isfinite(hi) else f"short, wall > {lo:g} mm",
                (a[:, 0] == 0) & (a[:, 1] >= lo) & (a[:, 1] < hi)) for lo, hi in WALL_BANDS_MM]
    print(f"  {scenario}: {'markers':<24}{'truth':>6}{'missed':>8}{'mean err mm':>12}{'dx mm':>8}{'dy mm':>8}")
    for name, rows_in in groups:
        g = a[rows_in]
        found = g[np.isfinite(g[:, 2])]
        err, dx, dy = (f"{np.mean(found[:, k]):.2f}" if len(found) else "-" for k in (2, 3, 4))
        print(f"  {'':<{len(scenario) + 1}} {name:<24}{len(g):>6}{len(g) - len(found):>8}{err:>12}{dx:>8}{dy:>8}")


def phantom_accuracy(preset: Path, seeds: list[int], n_frames: int | None, overlays: int, out_dir: Path,
                     breakdown: bool = False) -> None:
    params = load_preset(preset)
    print(f"accuracy: {preset.name}, one-to-one matching within {CUTOFF_MM:g} mm")
    print(f"{'scenario':<15}{'seed':>5}{'frames':>7}{'truth':>7}{'found':>7}{'recall':>8}{'precision':>10}"
          f"{'F1':>7}{'mean err mm':>12}{'FP':>5}{'FP on artefacts':>16}{'wall err mm':>12}{'tip right':>10}")
    table: dict[str, list[tuple[float, float, float, float]]] = {}
    detail: dict[str, list] = {}
    for scenario in SCENARIOS:
        for seed in seeds:
            phantom = generate_phantom(scenario, seed=seed, n_frames=n_frames)
            truth = phantom.truth_points()
            detections = detect_scan(phantom.to_scan(), params)
            score = score_run(truth, detections, cutoff_mm=CUTOFF_MM)
            t = score.totals
            near = on_artefacts(score, detections, truth)
            wall_mm, tip_right = wall_and_tip(truth, detections)
            print(f"{scenario:<15}{seed:>5}{t.n_frames:>7}{t.n_truth:>7}{t.n_detections:>7}{t.recall:>8.3f}"
                  f"{t.precision:>10.3f}{t.f1:>7.3f}{score.error.mean_mm:>12.3f}{t.n_incorrect:>5}{near:>16}"
                  f"{wall_mm:>12.2f}{tip_right:>10.2f}")
            table.setdefault(scenario, []).append((t.recall, t.precision, t.f1, score.error.mean_mm))
            if breakdown:
                detail.setdefault(scenario, []).extend(breakdown_rows(score, truth))
            if overlays > 0:
                out_dir.mkdir(parents=True, exist_ok=True)
                for path in write_overlays(phantom, params, score, detections, overlays, out_dir):
                    print(f"    wrote {path}")
    if len(seeds) > 1:
        print(f"median over seeds {','.join(map(str, seeds))}:")
        for scenario, rows in table.items():
            r, p, f, e = (statistics.median(v) for v in zip(*rows))
            print(f"{scenario:<15}{'':>5}{'':>7}{'':>7}{'':>7}{r:>8.3f}{p:>10.3f}{f:>7.3f}{e:>12.3f}")
    if breakdown:
        print(f"by marker kind and wall distance, seeds {','.join(map(str, seeds))} together:")
        for scenario, rows in detail.items():
            print_breakdown(scenario, rows)


def _sheet(tiles: list[np.ndarray], columns: int) -> np.ndarray:
    h, w = tiles[0].shape[:2]
    rows = (len(tiles) + columns - 1) // columns
    sheet = np.zeros((rows * h, columns * w, 3), np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile
    return sheet


KCL_BACKGROUND_FRAMES = range(60, 100)
KCL_REGION = (110, 125, 210, 270)  # x0, y0, x1, y1 px: the lower aorta
KCL_DEPTH_GRAY = 15.0


def kcl_reference(scan):
    """Reference marker positions in the real series by background subtraction (module docstring)."""
    from utmr.points import empty_points_for_scan

    background = np.median(np.stack([scan.display(i).astype(np.float32) for i in KCL_BACKGROUND_FRAMES]), axis=0)
    lumen = cv2.erode((cv2.GaussianBlur(background, (0, 0), 1.5) > 60).astype(np.uint8), np.ones((3, 3), np.uint8))
    x0, y0, x1, y1 = KCL_REGION
    region = np.zeros(lumen.shape, bool)
    region[y0 + 1:y1, x0 + 1:x1] = True
    truth = empty_points_for_scan(scan, "truth")
    for i, frame in enumerate(truth.frames):
        d = scan.display(i).astype(np.float32) - background
        dog = cv2.GaussianBlur(d, (0, 0), 1.0) - cv2.GaussianBlur(d, (0, 0), 3.0)
        found = (dog <= cv2.erode(dog, np.ones((5, 5), np.uint8))) & (dog < -KCL_DEPTH_GRAY) & lumen.astype(bool) & region
        points = []
        for y, x in zip(*np.nonzero(found)):
            w = np.clip(-dog[y - 1:y + 2, x - 1:x + 2], 0, None)
            yy, xx = np.mgrid[y - 1:y + 2, x - 1:x + 2]
            points.append(((w * xx).sum() / w.sum(), (w * yy).sum() / w.sum()))
        frame.points, frame.status = np.array(points, float).reshape(-1, 2), None
    truth.extra = {"generator": "benchmarks/accuracy_bench.py kcl_reference (background subtraction)"}
    return truth


def kcl_look(out_dir: Path) -> None:
    from utmr.points import save_points
    from utmr.scan import read_scan

    scan = read_scan(KCL)
    params = load_preset(preset_path("kcl"))
    detections = detect_scan(scan, params)
    counts = [len(f.points) for f in detections.frames]
    print(f"\nkcl preset on {KCL.name}: markers per frame")
    for start in range(0, len(counts), 25):
        print(f"  frames {start:>2}-{min(start + 24, len(counts) - 1):>2}: "
              + " ".join(f"{c}" for c in counts[start:start + 25]))
    reference = kcl_reference(scan)
    out_dir.mkdir(parents=True, exist_ok=True)
    save_points(reference, out_dir / "kcl_reference_truth.json", force=True)
    score = score_run(reference, detections, cutoff_mm=CUTOFF_MM)
    t = score.totals
    print(f"  against the background-subtraction reference ({t.n_truth} voids in frames "
          f"{min(i for i, f in enumerate(reference.frames) if len(f.points))}-"
          f"{max(i for i, f in enumerate(reference.frames) if len(f.points))}): recall {t.recall:.3f}, "
          f"precision {t.precision:.3f}, F1 {t.f1:.3f}, mean error {score.error.mean_mm:.3f} mm; "
          f"{sum(counts[50:])} detections in frames 50-99")
    box = (115, 125, 205, 305)  # the lower aorta down to the bright spot, x0, y0, x1, y1 px
    for name, frames, per_sheet, shrink in (("early", range(0, 31), 8, 1), ("late", range(50, 100), 25, 2)):
        frames = list(frames)
        for first in range(0, len(frames), per_sheet):
            tiles = []
            for i in frames[first:first + per_sheet]:
                rgb = overlay(scan.display(i), box, detections_xy=detections.frames[i].points,
                              title=f"frame {i}: {counts[i]}")
                tiles.append(cv2.resize(rgb, (rgb.shape[1] // shrink, rgb.shape[0] // shrink),
                                        interpolation=cv2.INTER_AREA))
            path = out_dir / f"kcl_{name}_{frames[first]:02d}.png"
            _save_png(path, _sheet(tiles, min(len(tiles), 8 if shrink == 1 else 13)))
            print(f"  wrote {path}")


TEMPLATE_SIZE_PX = 7
TEMPLATE_WALL_MM = 3.0


def write_templates(folder: Path) -> list[Path]:
    """The phantom's mean marker templates (see the module docstring), written to ``folder``."""
    from utmr.pipeline.markers import cut_template, save_template

    written = []
    for scenario in SCENARIOS:
        phantom = generate_phantom(scenario, seed=0)
        scan = phantom.to_scan()
        patches: dict[str, list[np.ndarray]] = {"short": [], "tip": []}
        for i, t in enumerate(phantom.truth):
            image = scan.display(i).astype(np.float32)
            for xy, index, wall in zip(t.markers_xy, t.marker_index, t.wall_distance_mm):
                if wall < TEMPLATE_WALL_MM:
                    continue
                try:
                    patches["tip" if index == 0 else "short"].append(cut_template(image, xy, TEMPLATE_SIZE_PX))
                except ValueError:
                    continue
        for kind, found in patches.items():
            path = folder / f"phantom_{scenario}_{kind}.png"
            written.append(save_template(path, np.mean(found, axis=0), force=True))
            print(f"wrote {path}: mean of {len(found)} patches")
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", type=Path, default=preset_path("phantom"), help="preset for the phantom")
    parser.add_argument("--seeds", default="0", help="phantom seeds, comma-separated (default 0)")
    parser.add_argument("--frames", type=int, default=None, help="phantom frames (default: the scenario's 40)")
    parser.add_argument("--overlays", type=int, default=0, metavar="K", help="write the K worst frames as PNGs")
    parser.add_argument("--breakdown", action="store_true",
                        help="errors and misses by marker kind and wall distance")
    parser.add_argument("--kcl", action="store_true", help="also run the kcl preset on the real series")
    parser.add_argument("--out", type=Path, default=PROJECT_ROOT / "bench-output", help="folder for pictures")
    parser.add_argument("--write-templates", action="store_true",
                        help="rewrite the templates of data/presets/phantom_templates.json first")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    if args.write_templates:
        write_templates(PROJECT_ROOT / "data" / "templates")
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    phantom_accuracy(args.preset, seeds, args.frames, args.overlays, args.out, args.breakdown)
    if args.kcl and KCL.is_dir():
        kcl_look(args.out)


if __name__ == "__main__":
    main()
