"""The synthetic phantom: its truth matches its images, it is deterministic, and both scenarios
have the sizes, anatomy and headers they promise."""

from __future__ import annotations

import numpy as np
import pydicom
import pytest
from scipy.ndimage import distance_transform_edt, gaussian_filter, label

from utmr.atomic import OUTPUT_RECORD
from utmr.errors import UtmrError
from utmr.phantom import SCENARIOS, PhantomConfig, generate_phantom, resolve_config, write_phantom
from utmr.phantom.acquisition import KSpaceSampler
from utmr.phantom.anatomy import hr_grid_mm
from utmr.phantom.voids import build_kernel
from utmr.phantom.wire import marker_offsets_mm
from utmr.points import check_matches_scan, load_points
from utmr.scan import read_scan

FRAMES = (0, 8, 16, 24, 32)


def without_markers(config: PhantomConfig) -> PhantomConfig:
    """The same scene, wire motion and noise, but markers that disturb nothing."""
    return config.with_changes(marker_susceptibility_ppm=0.0, marker_radius_mm=1e-3, tip_marker_radius_mm=1e-3)


@pytest.fixture(scope="module")
def pairs():
    """Per scenario: (phantom, the same phantom without marker voids), 40 frames, seed 0."""
    return {name: (generate_phantom(c), generate_phantom(without_markers(c))) for name, c in SCENARIOS.items()}


@pytest.fixture(params=list(SCENARIOS))
def pair(request, pairs):
    return pairs[request.param]


def marker_drop(phantom, reference, index):
    """Signal the markers removed in frame ``index`` (rescaled units, positive = darker)."""
    return reference.rescaled()[index] - phantom.rescaled()[index]


def all_marker_points(truth):
    return np.concatenate([truth.markers_xy, truth.hidden_xy]) if len(truth.hidden_xy) else truth.markers_xy


# --- truth against the images -----------------------------------------------------------------


def test_every_visible_marker_is_a_void_centred_on_its_truth_point(pair):
    phantom, reference = pair
    config = phantom.config
    offsets = []
    for index in FRAMES:
        drop = marker_drop(phantom, reference, index)
        truth = phantom.truth[index]
        assert len(truth.markers_xy) >= 5
        for x, y in truth.markers_xy:
            ix, iy = int(round(x)), int(round(y))
            window = drop[iy - 2:iy + 3, ix - 2:ix + 3]
            assert window.max() >= 0.8 * config.visibility_cnr * config.noise_sigma
            weight = np.clip(window, 0, None)
            yy, xx = np.mgrid[iy - 2:iy + 3, ix - 2:ix + 3]
            offsets.append(((weight * xx).sum() / weight.sum() - x, (weight * yy).sum() / weight.sum() - y))
    offsets = np.array(offsets)
    assert np.all(np.hypot(*offsets.T) < 1.0)
    # Across columns the void is centred on the marker; down the rows (read-out) the
    # susceptibility shift displaces it by a fraction of a pixel.
    assert abs(offsets[:, 0].mean()) < 0.1
    assert abs(offsets[:, 1].mean()) < 0.4


def test_isolated_visible_markers_are_dark_spots_in_the_noisy_frame(pairs):
    """Without any reference: in the frame itself, a visible marker away from the wall and from
    other markers is darker than the lumen around it by several noise standard deviations."""
    phantom = pairs["good_contrast"][0]
    sigma = phantom.config.noise_sigma
    rows, cols = phantom.frames.shape[1:]
    yy, xx = np.mgrid[:rows, :cols]
    checked = 0
    for index in FRAMES:
        image = gaussian_filter(phantom.rescaled()[index], 0.7)
        truth = phantom.truth[index]
        points = all_marker_points(truth)
        for (x, y), wall in zip(truth.markers_xy, truth.wall_distance_mm):
            others = np.hypot(*(points - [x, y]).T)
            if wall < 2 * max(phantom.pixel_spacing_mm) or np.sort(others)[1] < 8:
                continue
            r = np.hypot(xx - x, yy - y)
            ring = (r >= 3) & (r <= 5) & phantom.lumen_mask
            assert image[r <= 2].min() < np.percentile(image[ring], 25) - 2 * sigma
            checked += 1
    assert checked >= 10


def test_away_from_markers_the_wire_changes_nothing(pair):
    phantom, reference = pair
    rows, cols = phantom.frames.shape[1:]
    yy, xx = np.mgrid[:rows, :cols]
    truth = phantom.truth[0]  # the wire is at rest: no motion ghosts
    far = np.ones((rows, cols), dtype=bool)
    for x, y in all_marker_points(truth):
        far &= np.hypot(xx - x, yy - y) > 8
    drop = marker_drop(phantom, reference, 0)
    assert np.abs(drop[far]).max() < 2 * phantom.config.noise_sigma
    assert np.abs(drop[~far]).max() > 5 * phantom.config.noise_sigma


def test_hidden_markers_in_view_leave_no_real_void(pair):
    phantom, reference = pair
    config = phantom.config
    rows, cols = phantom.frames.shape[1:]
    checked = 0
    for index in FRAMES:
        drop = marker_drop(phantom, reference, index)
        truth = phantom.truth[index]
        for (x, y), reason in zip(truth.hidden_xy, truth.hidden_reason):
            assert reason in ("outside_view", "out_of_plane", "faint")
            ix, iy = int(round(x)), int(round(y))
            if reason == "outside_view":
                assert not (1 <= x <= cols - 2 and 1 <= y <= rows - 2)
                continue
            near_visible = [np.hypot(x - vx, y - vy) < 6 for vx, vy in truth.markers_xy]
            if any(near_visible):
                continue
            assert drop[iy - 1:iy + 2, ix - 1:ix + 2].max() < (config.visibility_cnr + 1.5) * config.noise_sigma
            checked += 1
    if phantom.config.scenario == "good_contrast":
        assert checked > 0  # the thin slice loses markers out of plane


def test_truth_lists_only_visible_markers_and_records_the_rest(pair):
    phantom, _ = pair
    doc = phantom.truth_points()
    for frame, truth in zip(doc.frames, phantom.truth):
        assert frame.points.shape == truth.markers_xy.shape
        assert set(frame.extra["marker_index"]).isdisjoint(frame.extra["hidden_index"])
        assert len(frame.extra["hidden"]) == len(truth.hidden_xy)
        assert len(frame.extra["wall_distance_mm"]) == len(truth.markers_xy)
        assert np.allclose(frame.extra["tip"], truth.tip_xy, atol=1e-3)
    indices = [i for t in phantom.truth for i in t.marker_index]
    assert 0 in indices  # the tip marker is seen
    assert max(indices) > phantom.config.short_marker_count  # and markers past the five short ones


ON_WALL = ("ostium_bubble", "wall_bubble", "calcification")


@pytest.fixture(scope="module")
def artefact_drops(pairs):
    """Per scenario: (signal the static artefacts remove in frame 0, the frame without them)."""
    out = {}
    for name, (phantom, _) in pairs.items():
        clean = generate_phantom(phantom.config.with_changes(artefact_kinds=())).rescaled()[0]
        out[name] = (clean - phantom.rescaled()[0], clean)
    return out


def test_static_artefacts_sit_on_the_wall_or_outside_the_lumen(pair, artefact_drops):
    """Each artefact darkens the frame where it is; those on the wall straddle the lumen's edge,
    the others lie outside; all but bubbles in the filling notch the lumen's edge (a lumen pixel
    loses more than 20 % of its signal)."""
    phantom, _ = pair
    config = phantom.config
    assert phantom.artefact_kinds == config.artefact_kinds
    assert len(phantom.artefacts_xy) == len(phantom.artefact_reach_mm) == len(config.artefact_kinds)
    drop, clean = artefact_drops[config.scenario]
    rows, cols = phantom.frames.shape[1:]
    yy, xx = np.mgrid[:rows, :cols]
    sy, sx = phantom.pixel_spacing_mm
    for kind, (x, y), reach in zip(phantom.artefact_kinds, phantom.artefacts_xy, phantom.artefact_reach_mm):
        near = np.hypot((xx - x) * sx, (yy - y) * sy) <= reach + 1.0
        assert drop[near].max() > 4 * config.noise_sigma, kind
        if kind in ON_WALL:
            assert phantom.lumen_mask[near].any() and not phantom.lumen_mask[near].all(), kind
        else:
            assert not phantom.lumen_mask[int(round(y)), int(round(x))], kind
        if kind != "filling_bubble":
            edge = near & phantom.lumen_mask
            assert (drop[edge] / clean[edge]).max() > 0.2, kind
    assert drop[~phantom.lumen_mask].max() > 4 * config.noise_sigma  # dark outside the lumen too


def test_no_visible_marker_lies_in_an_artefact_but_some_pass_close(pair, artefact_drops):
    phantom, _ = pair
    drop, clean = artefact_drops[phantom.config.scenario]
    dark = (drop > 0.2 * np.maximum(clean, 1.0)) & (drop > 3 * phantom.config.noise_sigma)
    sy, sx = phantom.pixel_spacing_mm
    closest = np.full(len(phantom.artefacts_xy), np.inf)
    for truth in phantom.truth:
        for x, y in truth.markers_xy:
            ix, iy = int(round(x)), int(round(y))
            assert not dark[iy - 1:iy + 2, ix - 1:ix + 2].any()
        points = all_marker_points(truth)
        d = np.hypot((points[:, None, 0] - phantom.artefacts_xy[None, :, 0]) * sx,
                     (points[:, None, 1] - phantom.artefacts_xy[None, :, 1]) * sy)
        closest = np.minimum(closest, d.min(axis=0))
    on_wall = np.array([k != "filling_bubble" for k in phantom.artefact_kinds])
    assert np.any(closest[on_wall] < phantom.artefact_reach_mm[on_wall] + 8.0)  # markers pass close by


def test_artefacts_are_deterministic_and_depend_on_the_seed():
    a = generate_phantom("good_contrast", seed=3, n_frames=2)
    b = generate_phantom("good_contrast", seed=3, n_frames=2)
    c = generate_phantom("good_contrast", seed=4, n_frames=2)
    assert np.array_equal(a.artefacts_xy, b.artefacts_xy) and a.artefact_kinds == b.artefact_kinds
    assert not np.allclose(a.artefacts_xy, c.artefacts_xy)
    doc = a.truth_points()
    assert doc.extra["artefact_kinds"] == list(a.artefact_kinds)
    assert np.allclose(doc.extra["artefacts"], a.artefacts_xy, atol=1e-3)


def test_wall_distances_agree_with_the_lumen_mask(pair):
    phantom, _ = pair
    sy, sx = phantom.pixel_spacing_mm
    inside = distance_transform_edt(phantom.lumen_mask, sampling=(sy, sx))
    differences, distances = [], []
    for truth in phantom.truth:
        for (x, y), wall in zip(truth.markers_xy, truth.wall_distance_mm):
            distances.append(wall)
            coarse = inside[int(round(y)), int(round(x))]
            if coarse > 0:
                differences.append(wall - coarse)
    distances = np.array(distances)
    assert distances.min() >= phantom.config.wire_diameter_mm / 2
    assert distances.min() < 1.0  # the wire touches the wall at times
    assert np.median(np.abs(differences)) < 0.75 * max(sx, sy)


def test_seed_point_is_in_the_aorta_away_from_the_wire(pair):
    phantom, _ = pair
    x, y = phantom.seed_xy
    assert phantom.lumen_mask[int(round(y)), int(round(x))]
    assert y < 0.3 * phantom.frames.shape[1]
    for truth in phantom.truth:
        points = all_marker_points(truth)
        assert np.hypot(*(points - phantom.seed_xy).T).min() > 8
    assert phantom.truth_points().extra["seed"] == pytest.approx(list(phantom.seed_xy), abs=1e-3)


def test_wire_is_pushed_and_retracted(pair):
    phantom, _ = pair
    sy, sx = phantom.pixel_spacing_mm
    tips = np.array([t.tip_xy for t in phantom.truth])
    travel = np.hypot((tips[:, 0] - tips[0, 0]) * sx, (tips[:, 1] - tips[0, 1]) * sy)
    assert travel.max() > 0.8 * phantom.config.push_amplitude_mm
    assert travel[-1] < 1.0
    assert np.all(tips[:, 1].min() < tips[0, 1])  # pushed towards the head (up the image)


# --- determinism, scenarios, anatomy ----------------------------------------------------------


def test_same_seed_same_phantom_other_seed_other_phantom():
    a = generate_phantom("good_contrast", seed=7, n_frames=3)
    b = generate_phantom("good_contrast", seed=7, n_frames=3)
    c = generate_phantom("good_contrast", seed=8, n_frames=3)
    assert np.array_equal(a.frames, b.frames)
    assert np.array_equal(a.lumen_mask, b.lumen_mask)
    for ta, tb in zip(a.truth, b.truth):
        assert np.array_equal(ta.markers_xy, tb.markers_xy)
        assert np.array_equal(ta.hidden_xy, tb.hidden_xy)
    assert not np.array_equal(a.frames, c.frames)
    assert not np.allclose(a.truth[0].tip_xy, c.truth[0].tip_xy)


@pytest.mark.parametrize(
    "name, shape, spacing, slice_mm, sequence, background",
    [
        ("good_contrast", (192, 132), (1.25, 1.25), 8.0, "GR", "dark"),
        ("low_contrast", (208, 156), (1.346, 1.346), 20.0, "SE", "bright"),
    ],
)
def test_scenarios_have_their_acquisition(name, shape, spacing, slice_mm, sequence, background):
    phantom = generate_phantom(name, n_frames=2)
    config = phantom.config
    assert phantom.frames.shape == (2, *shape)
    assert phantom.frames.dtype == np.uint16 and phantom.frames.max() < 4096
    assert phantom.pixel_spacing_mm == spacing
    assert (config.slice_thickness_mm, config.sequence, config.background) == (slice_mm, sequence, background)
    fov = (shape[0] * spacing[0], shape[1] * spacing[1])
    assert fov == pytest.approx({"good_contrast": (240, 165), "low_contrast": (280, 210)}[name], abs=0.5)
    assert phantom.frame_interval_s == 0.5
    assert resolve_config(name).n_frames == 40 and resolve_config(name, n_frames=3).n_frames == 3
    image = phantom.rescaled()[0]
    lumen, outside = np.median(image[phantom.lumen_mask]), np.median(image[~phantom.lumen_mask])
    assert (outside / lumen < 0.2) == (background == "dark")


def test_unknown_scenario_and_bad_config_are_refused():
    with pytest.raises(UtmrError, match="unknown"):
        generate_phantom("nonsense")
    with pytest.raises(UtmrError, match="n_frames"):
        generate_phantom("good_contrast", n_frames=0)
    with pytest.raises(UtmrError, match="sequence"):
        SCENARIOS["good_contrast"].with_changes(sequence="EPI")


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_aorta_and_iliac_diameters(name):
    phantom = generate_phantom(name, n_frames=1)
    mask = phantom.lumen_mask
    sy, sx = phantom.pixel_spacing_mm
    rows = mask.shape[0]
    column = int(round(phantom.seed_xy[0]))
    widths = []
    for r in range(int(0.28 * rows), int(0.40 * rows)):
        runs, _ = label(mask[r])
        if runs[column]:
            widths.append((runs == runs[column]).sum() * sx)
    assert np.median(widths) == pytest.approx(31.0, abs=1.5)
    inside = distance_transform_edt(mask, sampling=(sy, sx))
    ridges = []
    for r in range(int(0.80 * rows), int(0.95 * rows)):
        runs, n = label(mask[r])
        assert n == 2  # two iliac arteries
        ridges += [inside[r][runs == k].max() for k in (1, 2)]
    assert 2 * np.median(ridges) == pytest.approx(19.0, abs=1.5)


# --- the physical pieces -----------------------------------------------------------------------


def test_native_pixel_centres_sample_the_scene_where_the_convention_says():
    config = SCENARIOS["good_contrast"]
    sampler = KSpaceSampler(config.with_changes(kspace_filter=0.0))
    x, y = hr_grid_mm(config)
    sy, sx = config.pixel_spacing_mm
    centre_px = (40.3, 70.6)  # [x, y] native pixels
    blob = np.exp(-((x - centre_px[0] * sx) ** 2 + (y - centre_px[1] * sy) ** 2) / (2 * 3.0**2))
    image = np.abs(sampler.image(sampler.kspace(blob.astype(np.complex64))))
    yy, xx = np.mgrid[: image.shape[0], : image.shape[1]]
    assert (xx * image).sum() / image.sum() == pytest.approx(centre_px[0], abs=0.02)
    assert (yy * image).sum() / image.sum() == pytest.approx(centre_px[1], abs=0.02)
    for col, row in ((40, 71), (41, 70), (38, 73)):
        expected = np.exp(-(((col - centre_px[0]) * sx) ** 2 + ((row - centre_px[1]) * sy) ** 2) / (2 * 3.0**2))
        assert image[row, col] == pytest.approx(expected, abs=2e-3)


def test_voids_fade_as_the_marker_leaves_the_slice():
    config = SCENARIOS["good_contrast"]
    kernel = build_kernel(config, config.marker_radius_mm, config.marker_susceptibility_ppm)
    depths = np.arange(0.0, kernel.reaches_beyond_mm + 1.0, 0.5)
    darkest = np.array([np.abs(kernel.modulation(z)).min() for z in depths])
    half = config.slice_thickness_mm / 2
    assert darkest[0] < 0.5
    beyond = darkest[depths >= half]
    assert np.all(np.diff(beyond) >= -1e-3)  # fading monotonically once out of the slice
    assert beyond[-1] > 0.99
    bigger = build_kernel(config, config.tip_marker_radius_mm, config.marker_susceptibility_ppm)
    assert bigger.half > kernel.half  # the tip marker's field reaches further
    in_plane = np.abs(kernel.modulation(0.0))
    assert (np.abs(bigger.modulation(0.0)) < 0.5).sum() > (in_plane < 0.5).sum()


def test_marker_pattern():
    config = SCENARIOS["good_contrast"]
    offsets = marker_offsets_mm(config)
    gaps = np.diff(offsets)
    n = config.short_marker_count
    assert offsets[0] == config.tip_marker_offset_mm
    assert np.allclose(gaps[:n], config.short_marker_spacing_mm)
    assert np.allclose(gaps[n:], config.long_marker_spacing_mm)
    assert offsets[-1] <= config.wire_length_mm
    custom = marker_offsets_mm(config.with_changes(short_marker_count=3, short_marker_spacing_mm=8.0,
                                                   long_marker_spacing_mm=50.0))
    assert np.allclose(np.diff(custom)[:4], [8.0, 8.0, 8.0, 50.0])


def test_stationary_wire_without_noise_gives_identical_frames():
    config = SCENARIOS["good_contrast"].with_changes(motion="stationary", noise_sigma=0.0)
    phantom = generate_phantom(config, n_frames=3)
    assert np.array_equal(phantom.frames[0], phantom.frames[2])
    assert np.allclose(phantom.truth[0].markers_xy, phantom.truth[2].markers_xy)


def test_a_moving_wire_ghosts_only_with_ghosting_on():
    config = SCENARIOS["good_contrast"].with_changes(noise_sigma=0.0, artefact_kinds=(), n_frames=12)

    def far_change(cfg):
        phantom = generate_phantom(cfg)
        reference = generate_phantom(without_markers(cfg))
        tips = np.array([t.tip_xy for t in phantom.truth])
        moving = int(np.argmax(np.hypot(*np.diff(tips, axis=0).T))) + 1
        assert np.hypot(*(tips[moving] - tips[moving - 1])) > 2.0
        rows, cols = phantom.frames.shape[1:]
        yy, xx = np.mgrid[:rows, :cols]
        far = np.ones((rows, cols), dtype=bool)
        for x, y in all_marker_points(phantom.truth[moving]):
            far &= np.hypot(xx - x, yy - y) > 10
        return np.abs(marker_drop(phantom, reference, moving)[far]).max()

    assert far_change(config) > 40.0
    assert far_change(config.with_changes(ghosting=False)) < 10.0


# --- scan, points file and DICOM -------------------------------------------------------------


def test_to_scan_and_truth_points_match(tmp_path):
    phantom = generate_phantom("low_contrast", n_frames=3, seed=2)
    scan = phantom.to_scan()
    slope, intercept = phantom.rescale
    assert np.array_equal(scan.raw, phantom.frames)
    assert np.allclose(scan.frames, phantom.frames * np.float32(slope) + intercept)
    assert scan.pixel_spacing_mm == phantom.pixel_spacing_mm
    assert scan.frame_interval_s == pytest.approx(0.5)
    assert scan.header["manufacturer"] == "utmr" and scan.header["slice_thickness_mm"] == 20.0
    points = phantom.truth_points()
    check_matches_scan(points, scan)
    assert points.kind == "truth" and points.extra["scenario"] == "low_contrast"
    assert [f.source for f in points.frames] == scan.sources


def test_write_phantom_dicom_headers_and_truth(tmp_path):
    phantom = generate_phantom("good_contrast", n_frames=3, seed=4)
    out = write_phantom(phantom, tmp_path / "series")
    names = sorted(p.name for p in out.iterdir())
    assert names == [OUTPUT_RECORD, "IM_0001", "IM_0002", "IM_0003", "truth.json"]
    datasets = [pydicom.dcmread(out / f"IM_000{i}") for i in (1, 2, 3)]
    first = datasets[0]
    assert first.file_meta.TransferSyntaxUID == pydicom.uid.ExplicitVRLittleEndian
    assert first.SOPClassUID == pydicom.uid.MRImageStorage
    assert (first.Manufacturer, first.ManufacturerModelName) == ("utmr", "synthetic phantom")
    assert first.SeriesDescription == "good_contrast" and first.ScanningSequence == "GR"
    assert float(first.MagneticFieldStrength) == 1.5 and float(first.SliceThickness) == 8.0
    assert float(first.RepetitionTime) > float(first.EchoTime) > 0 and float(first.FlipAngle) == 15
    assert [float(v) for v in first.PixelSpacing] == [1.25, 1.25]
    assert (first.Rows, first.Columns) == (192, 132)
    assert (first.BitsAllocated, first.BitsStored, first.HighBit, first.PixelRepresentation) == (16, 12, 11, 0)
    assert float(first.RescaleSlope) == phantom.rescale[0] and float(first.RescaleIntercept) == 0
    assert float(first.WindowWidth) > 0
    assert [float(v) for v in first.ImageOrientationPatient] == [1, 0, 0, 0, 0, -1]
    assert [int(ds.InstanceNumber) for ds in datasets] == [1, 2, 3]
    times = [float(ds.AcquisitionTime) for ds in datasets]
    assert np.allclose(np.diff(times), 0.5)
    assert len({ds.SOPInstanceUID for ds in datasets}) == 3
    assert len({ds.SeriesInstanceUID for ds in datasets}) == 1
    for ds, frame in zip(datasets, phantom.frames):
        assert np.array_equal(ds.pixel_array, frame)

    scan = read_scan(out)
    assert np.array_equal(scan.raw, phantom.frames)
    assert scan.header["model"] == "synthetic phantom"
    in_memory = phantom.to_scan()
    assert scan.window == in_memory.window  # the files and the phantom in memory show the same grays
    assert all(np.array_equal(scan.display(i), in_memory.display(i)) for i in range(scan.n_frames))
    truth = load_points(out / "truth.json")
    check_matches_scan(truth, scan)
    assert truth.scan == scan.name == "series:good_contrast"  # utmr compare sees one scan
    assert phantom.truth_points().scan == phantom.to_scan().name
    for frame, expected in zip(truth.frames, phantom.truth):
        assert np.allclose(frame.points, expected.markers_xy, atol=1e-4)
        assert {"hidden", "tip", "wall_distance_mm", "spline"} <= set(frame.extra)
    assert truth.extra["seed"] == pytest.approx(list(phantom.seed_xy), abs=1e-3)

    again = write_phantom(phantom, tmp_path / "again")
    assert pydicom.dcmread(again / "IM_0002").SOPInstanceUID == datasets[1].SOPInstanceUID
    other = write_phantom(generate_phantom("good_contrast", n_frames=3, seed=5), tmp_path / "other")
    assert pydicom.dcmread(other / "IM_0001").StudyInstanceUID != first.StudyInstanceUID


def test_write_phantom_refuses_a_non_empty_folder_unless_forced(tmp_path):
    phantom = generate_phantom("good_contrast", n_frames=1)
    out = tmp_path / "series"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(UtmrError, match="not empty"):
        write_phantom(phantom, out)
    assert (out / "keep.txt").read_text() == "mine"
    with pytest.raises(UtmrError, match="did not write it"):
        write_phantom(phantom, out, force=True)
    (out / "keep.txt").unlink()
    write_phantom(generate_phantom("good_contrast", n_frames=2), out)
    write_phantom(phantom, out, force=True)
    assert sorted(p.name for p in out.iterdir()) == [OUTPUT_RECORD, "IM_0001", "truth.json"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
