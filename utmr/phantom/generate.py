"""Generating the phantom: the static scene once, then the wire's markers frame by frame.

Frame ``i`` is centred on time ``i * frame_interval_s``. Its truth (markers, tip, wall
distances, wire centreline) is the wire at that time; with ghosting on, the k-space segments
see the wire at their own times within the frame. Points are ``[x, y]`` native pixels with the
centre of the top-left pixel at ``(0, 0)``; millimetres come from ``pixel_spacing_mm``
``(row, col)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import map_coordinates, maximum_filter

from utmr.phantom.acquisition import KSpaceSampler, rician_magnitude, to_stored
from utmr.phantom.anatomy import Anatomy, build_anatomy
from utmr.phantom.artefacts import Artefact, place_artefacts
from utmr.phantom.config import PhantomConfig, resolve_config
from utmr.phantom.voids import VoidKernel, apply_spheres, build_kernel
from utmr.phantom.wire import WireMotion, WireTrack, build_motion, build_track, marker_offsets_mm

FOV_MARGIN_PX = 1.0  # a marker closer than this to the image border is not counted as visible
MIN_VOID_CONTRAST = 0.1  # ... nor one whose void removes less than this fraction of the signal
ORIENTATION_CORONAL = (1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
STREAM_KEY = 0x75746D72  # "utmr": separates the phantom's random streams from other seeds


@dataclass(frozen=True)
class FrameTruth:
    """What the phantom knows about one frame. Points are ``[x, y]`` native pixels."""

    markers_xy: np.ndarray  # (k, 2) visible markers, ordered from the tip
    marker_index: np.ndarray  # (k,) position in the wire's marker pattern (0 = tip marker)
    wall_distance_mm: np.ndarray  # (k,) in-plane distance of each visible marker to the lumen wall
    depth_mm: np.ndarray  # (k,) out-of-plane offset of each visible marker from the slice centre
    hidden_xy: np.ndarray  # (h, 2) markers on the wire in or near the view but not visible
    hidden_index: np.ndarray  # (h,)
    hidden_reason: tuple[str, ...]  # "outside_view", "out_of_plane" or "faint" per hidden marker
    tip_xy: np.ndarray  # (2,) end of the wire
    tip_wall_distance_mm: float
    wire_xy: np.ndarray  # (w, 2) wire centreline from the tip, 1 mm apart, inside the view


@dataclass(frozen=True, eq=False)
class Phantom:
    """A generated phantom scan with its ground truth."""

    frames: np.ndarray  # (n, rows, cols) uint16 stored values
    rescale: tuple[float, float]  # (slope, intercept): rescaled = stored * slope + intercept
    pixel_spacing_mm: tuple[float, float]  # (row, col)
    frame_interval_s: float
    config: PhantomConfig
    truth: tuple[FrameTruth, ...]
    seed_xy: np.ndarray  # (2,) a point inside the aorta, the same in every frame
    lumen_mask: np.ndarray  # (rows, cols) bool: lumen at native pixel centres
    artefacts_xy: np.ndarray  # (a, 2) centres of the static dark artefacts that are not markers
    artefact_kinds: tuple[str, ...]  # (a,) kind of each (utmr.phantom.artefacts)
    artefact_reach_mm: np.ndarray  # (a,) centre to the farthest edge of each artefact's dark void, in-plane
    window: tuple[float, float] = field(default=(0.0, 1.0))  # (center, width) in rescaled units

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def name(self) -> str:
        """The name of :meth:`to_scan` and the ``scan`` of :meth:`truth_points` by default."""
        return f"phantom-{self.config.scenario}-seed{self.config.seed}"

    @property
    def series_description(self) -> str:
        """DICOM ``SeriesDescription`` of the written series: the scenario's name."""
        return self.config.scenario

    @property
    def sources(self) -> list[str]:
        """File name of each frame as :func:`write_phantom` writes it."""
        return [f"IM_{i + 1:04d}" for i in range(self.n_frames)]

    def rescaled(self) -> np.ndarray:
        """Frames in rescaled units (float32)."""
        slope, intercept = self.rescale
        return self.frames.astype(np.float32) * np.float32(slope) + np.float32(intercept)

    def geometry(self) -> list[tuple[tuple[float, float, float], tuple[float, ...]]]:
        """Per frame ``(ImagePositionPatient, ImageOrientationPatient)``: coronal, LPS mm."""
        sy, sx = self.pixel_spacing_mm
        rows, cols = self.frames.shape[1:]
        position = (-(cols - 1) * sx / 2.0, self.config.slice_offset_mm, (rows - 1) * sy / 2.0)
        return [(position, ORIENTATION_CORONAL)] * self.n_frames

    def header(self) -> dict:
        """Summary fields in the keys of :attr:`utmr.scan.Scan.header`."""
        c = self.config
        rows, cols = self.frames.shape[1:]
        return {
            "manufacturer": "utmr",
            "model": "synthetic phantom",
            "field_strength_t": c.field_strength_t,
            "modality": "MR",
            "series_description": c.scenario,
            "sequence": f"{sequence_name(c)} {c.sequence} {sequence_variant(c)}",
            "slice_thickness_mm": c.slice_thickness_mm,
            "repetition_time_ms": c.repetition_time_ms,
            "echo_time_ms": c.echo_time_ms,
            "flip_angle_deg": c.flip_angle_deg,
            "pixel_spacing_mm": list(self.pixel_spacing_mm),
            "matrix": [rows, cols],
            "field_of_view_mm": [round(rows * self.pixel_spacing_mm[0], 3), round(cols * self.pixel_spacing_mm[1], 3)],
            "n_frames": self.n_frames,
            "frame_interval_s": self.frame_interval_s,
            "bits_stored": c.bits_stored,
            "transfer_syntax": "",
            "warnings": [],
        }

    def to_scan(self):
        """This phantom as a :class:`utmr.scan.Scan` (stored values kept in ``raw``)."""
        from utmr.scan import FrameGeometry, Scan, Window

        return Scan.from_arrays(
            self.rescaled(),
            pixel_spacing_mm=self.pixel_spacing_mm,
            frame_interval_s=self.frame_interval_s,
            name=self.name,
            header=self.header(),
            sources=self.sources,
            raw=self.frames,
            rescale=self.rescale,
            window=Window(*self.window),
            geometry=[FrameGeometry(p, o) for p, o in self.geometry()],
        )

    def truth_points(self, scan_name: str | None = None):
        """The truth as a :class:`utmr.points.PointsFile` (kind ``"truth"``) for the scan called
        ``scan_name`` (default :attr:`name`, the name of :meth:`to_scan`).

        Per frame, ``points`` are the visible markers (from the tip); ``extra`` holds
        ``marker_index``, ``hidden`` (points), ``hidden_index``, ``hidden_reason``, ``tip``,
        ``tip_wall_distance_mm``, ``wall_distance_mm`` (per visible marker), ``depth_mm`` and
        ``spline`` (the wire centreline from the tip). Top-level ``extra``: ``seed`` (a point in
        the aorta), ``scenario``, ``phantom_seed``, ``artefacts`` (centres), ``artefact_kinds``,
        ``artefact_reach_mm`` and ``generator``.
        """
        from utmr.points import FramePoints, PointsFile

        def r(values, digits=4):
            return np.round(np.asarray(values, dtype=float), digits).tolist()

        frames = []
        for i, (t, source) in enumerate(zip(self.truth, self.sources)):
            extra = {
                "marker_index": [int(k) for k in t.marker_index],
                "hidden": r(t.hidden_xy),
                "hidden_index": [int(k) for k in t.hidden_index],
                "hidden_reason": list(t.hidden_reason),
                "tip": r(t.tip_xy),
                "tip_wall_distance_mm": round(float(t.tip_wall_distance_mm), 4),
                "wall_distance_mm": r(t.wall_distance_mm),
                "depth_mm": r(t.depth_mm, 3),
                "spline": r(t.wire_xy, 3),
            }
            frames.append(FramePoints(frame=i, source=source, points=np.round(t.markers_xy, 4), extra=extra))
        rows, cols = self.frames.shape[1:]
        return PointsFile(
            kind="truth",
            scan=self.name if scan_name is None else scan_name,
            image_size=(int(cols), int(rows)),
            pixel_spacing_mm=(float(self.pixel_spacing_mm[0]), float(self.pixel_spacing_mm[1])),
            frames=frames,
            extra={
                "seed": r(self.seed_xy),
                "scenario": self.config.scenario,
                "phantom_seed": int(self.config.seed),
                "artefacts": r(self.artefacts_xy),
                "artefact_kinds": list(self.artefact_kinds),
                "artefact_reach_mm": r(self.artefact_reach_mm, 3),
                "generator": "utmr.phantom",
            },
        )


def sequence_name(config: PhantomConfig) -> str:
    """A scanner-style sequence name: ``"FFE"`` for gradient echo, ``"TSE"`` for turbo spin echo."""
    if config.sequence == "GR":
        return "FFE"
    return "TSE" if config.echo_train_length > 1 else "SE"


def sequence_variant(config: PhantomConfig) -> str:
    """DICOM ``SequenceVariant``: spoiled (``SP``) gradient echo, segmented k-space (``SK``) spin echo."""
    return "SP" if config.sequence == "GR" else "SK"


class _Scene:
    """The static parts of a phantom, and how to put the wire's markers into k-space."""

    def __init__(self, config: PhantomConfig, rngs: list[np.random.Generator]):
        self.config = config
        rng_anatomy, rng_wire, rng_artefacts = rngs
        self.anatomy: Anatomy = build_anatomy(config, rng_anatomy)
        self.track: WireTrack = build_track(config, self.anatomy, rng_wire)
        aorta = self.anatomy.vessels.tube("aorta").xy
        self.motion: WireMotion = build_motion(config, self.track, float(aorta[-1, 1]), rng_wire)
        ppm = config.marker_susceptibility_ppm
        self.short_kernel: VoidKernel = build_kernel(config, config.marker_radius_mm, ppm)
        self.tip_kernel: VoidKernel = build_kernel(config, config.tip_marker_radius_mm, ppm)
        self.offsets_mm = marker_offsets_mm(config)
        self.sampler = KSpaceSampler(config)

        static = self.anatomy.signal_hr.astype(np.complex64)
        self.seed_xy = self._seed_point()
        self.artefacts: list[Artefact] = place_artefacts(config, self.anatomy, self._travelled_track_mm(),
                                                         self.seed_xy * self.mm_per_px, rng_artefacts)
        for artefact in self.artefacts:
            kernel = build_kernel(config, artefact.radius_mm, artefact.susceptibility_ppm)
            apply_spheres(static, kernel, self.to_hr(artefact.centres_mm), artefact.depths_mm - config.slice_offset_mm)
        self.static_hr = static
        self.static_kspace = self.sampler.kspace(static)
        self.static_native = np.abs(self.sampler.image(self.static_kspace)).astype(np.float32)

    # coordinates ---------------------------------------------------------------------------
    @property
    def mm_per_px(self) -> np.ndarray:
        """``[col spacing, row spacing]``: multiplies ``[x, y]`` px into mm."""
        sy, sx = self.config.pixel_spacing_mm
        return np.array([sx, sy])

    def to_px(self, xy_mm: np.ndarray) -> np.ndarray:
        return np.asarray(xy_mm, dtype=float).reshape(-1, 2) / self.mm_per_px

    def to_hr(self, xy_mm: np.ndarray) -> np.ndarray:
        f = self.config.oversampling
        return (self.to_px(xy_mm) + 0.5) * f - 0.5

    # placement -----------------------------------------------------------------------------
    def _travelled_track_mm(self) -> np.ndarray:
        """In-plane points (mm, 0.5 mm apart, no sway) of the track the markers cover while recorded."""
        times = np.linspace(0.0, self.config.n_frames * self.config.frame_interval_s, 200)
        reach = float(np.max(self.motion.tip_arc_mm(times)))
        xy, _ = self.track.positions(np.arange(0.0, reach + 0.5, 0.5), 0.0, 0.0)
        return xy

    def _seed_point(self) -> np.ndarray:
        """On the aorta's centreline, above the highest point the tip reaches."""
        times = np.arange(self.config.n_frames) * self.config.frame_interval_s
        tip_arc = self.motion.tip_arc_mm(np.linspace(0, times[-1] + self.config.frame_interval_s, 200))
        tips, _ = self.track.positions(tip_arc, 0.0, 0.0)
        height = self.config.field_of_view_mm[0]
        y = float(np.clip(0.5 * tips[:, 1].min(), 0.07 * height, 0.2 * height))
        aorta = self.anatomy.vessels.tube("aorta").xy
        x = float(np.interp(y, aorta[:, 1], aorta[:, 0]))
        return self.to_px([[x, y]])[0]

    # per frame -----------------------------------------------------------------------------
    def wire_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Marker index, in-plane mm and depth mm of every marker that is on the track at ``t_s``."""
        arc = float(self.motion.tip_arc_mm(t_s)) - self.offsets_mm
        index = np.flatnonzero(arc >= 0.0)
        xy, depth = self.track.positions(arc[index], t_s, self.motion.handling(t_s))
        return index, xy, depth

    def marker_kspace(self, index: np.ndarray, xy_mm: np.ndarray, depth_mm: np.ndarray) -> np.ndarray | None:
        """Native k-space of the change the markers make to the static scene (None: no change)."""
        rows, cols = self.static_hr.shape
        centres = self.to_hr(xy_mm)
        z = depth_mm - self.config.slice_offset_mm
        kernels = [self.tip_kernel if k == 0 else self.short_kernel for k in index]
        boxes = []
        for (cx, cy), zi, kernel in zip(centres, z, kernels):
            h = kernel.half
            if abs(zi) >= kernel.reaches_beyond_mm:
                continue
            r0, c0 = int(np.round(cy)) - h, int(np.round(cx)) - h
            box = (max(r0, 0), max(c0, 0), min(r0 + 2 * h + 1, rows), min(c0 + 2 * h + 1, cols))
            if box[0] < box[2] and box[1] < box[3]:
                boxes.append(box)
        if not boxes:
            return None
        b = np.array(boxes)
        r0, c0, r1, c1 = int(b[:, 0].min()), int(b[:, 1].min()), int(b[:, 2].max()), int(b[:, 3].max())
        region = np.ones((r1 - r0, c1 - c0), dtype=np.complex64)
        for kernel_type in (self.tip_kernel, self.short_kernel):
            chosen = [i for i, k in enumerate(kernels) if k is kernel_type]
            if chosen:
                local = centres[chosen] - np.array([c0, r0])
                apply_spheres(region, kernel_type, local, z[chosen])
        change = self.static_hr[r0:r1, c0:c1] * (region - 1.0)
        return self.sampler.kspace_window(change, r0, c0)

    def truth_at(self, t_s: float, clean: np.ndarray) -> FrameTruth:
        """The truth of the frame centred on ``t_s`` whose noise-free magnitude is ``clean``.

        A marker is visible when it is inside the view and its void is real in the image: the
        noise-free frame is darker than the wire-free scene, within a pixel of the marker, by at
        least ``visibility_cnr`` noise standard deviations and ``MIN_VOID_CONTRAST`` of the signal.
        """
        c = self.config
        index, xy, depth = self.wire_at(t_s)
        px = self.to_px(xy)
        rows, cols = c.rows, c.cols
        in_view = ((px[:, 0] >= -0.5 + FOV_MARGIN_PX) & (px[:, 0] <= cols - 0.5 - FOV_MARGIN_PX)
                   & (px[:, 1] >= -0.5 + FOV_MARGIN_PX) & (px[:, 1] <= rows - 0.5 - FOV_MARGIN_PX))
        near_view = ((px[:, 0] >= -0.5) & (px[:, 0] <= cols - 0.5)
                     & (px[:, 1] >= -0.5) & (px[:, 1] <= rows - 0.5 + 20.0))
        z = depth - c.slice_offset_mm
        drop = maximum_filter(self.static_native - clean, size=3)
        void = map_coordinates(drop, [px[:, 1], px[:, 0]], order=1, mode="nearest")
        local = map_coordinates(self.static_native, [px[:, 1], px[:, 0]], order=1, mode="nearest")
        visible = in_view & (void >= MIN_VOID_CONTRAST * local) & (void >= c.visibility_cnr * c.noise_sigma)
        hidden = near_view & ~visible
        tip_arc = float(self.motion.tip_arc_mm(t_s))
        tip_xy, _ = self.track.positions([tip_arc], t_s, self.motion.handling(t_s))
        wire_arc = tip_arc - np.arange(0.0, tip_arc, 1.0)
        wire_xy, _ = self.track.positions(wire_arc, t_s, self.motion.handling(t_s))
        wire_px = self.to_px(wire_xy)
        inside = ((wire_px[:, 0] >= -0.5) & (wire_px[:, 0] <= cols - 0.5)
                  & (wire_px[:, 1] >= -0.5) & (wire_px[:, 1] <= rows - 0.5))
        return FrameTruth(
            markers_xy=px[visible],
            marker_index=index[visible],
            wall_distance_mm=self.anatomy.wall_distance_mm(xy[visible]),
            depth_mm=z[visible],
            hidden_xy=px[hidden],
            hidden_index=index[hidden],
            hidden_reason=tuple(
                "outside_view" if not v else "out_of_plane" if abs(zi) > c.slice_thickness_mm / 2.0 else "faint"
                for v, zi in zip(in_view[hidden], z[hidden])
            ),
            tip_xy=self.to_px(tip_xy)[0],
            tip_wall_distance_mm=float(self.anatomy.wall_distance_mm(tip_xy)[0]),
            wire_xy=wire_px[inside],
        )

    def frame_kspace(self, t_s: float) -> np.ndarray:
        """Native k-space of the frame centred on ``t_s``, one scene state per k-space segment."""
        c = self.config
        n = self.sampler.n_segments
        times = [t_s + ((s + 0.5) / n - 0.5) * c.frame_interval_s for s in range(n)]
        states = [self.wire_at(t) for t in times]
        kspaces: list[np.ndarray] = []
        for s, (index, xy, depth) in enumerate(states):
            if s > 0 and _same_state(states[s - 1], (index, xy, depth)):
                kspaces.append(kspaces[-1])
                continue
            change = self.marker_kspace(index, xy, depth)
            kspaces.append(self.static_kspace if change is None else self.static_kspace + change)
        return self.sampler.combine_segments(kspaces)


def _same_state(a, b) -> bool:
    return a[0].shape == b[0].shape and np.array_equal(a[0], b[0]) and np.allclose(a[1], b[1], atol=1e-6) \
        and np.allclose(a[2], b[2], atol=1e-6)


def display_window(rescaled: np.ndarray) -> tuple[float, float]:
    """A scanner-like ``(center, width)`` for frames in rescaled units.

    Like the scanner's windows on the shared real series: from about a tenth of the bright
    lumen level (99th percentile) to about one and a half times it, so the lumen shows mid-grey.
    """
    level = max(float(np.percentile(rescaled, 99.0)), 1.0)
    low, high = 0.1 * level, 1.55 * level
    return (low + high) / 2.0, high - low


def frame_window(rescaled: np.ndarray) -> tuple[int, int]:
    """The ``(center, width)`` a frame's DICOM header carries: :func:`display_window` of that
    frame, rounded to whole rescaled units."""
    center, width = display_window(rescaled)
    return round(center), round(width)


def series_window(rescaled_frames: np.ndarray) -> tuple[float, float]:
    """The series window a reader of the phantom's DICOM series takes (the median over the
    frames of :func:`frame_window`, as :func:`utmr.scan.read_scan` does), so the phantom in
    memory and read back from its files show the same gray levels."""
    windows = np.array([frame_window(frame) for frame in rescaled_frames], np.float64)
    return float(np.median(windows[:, 0])), float(np.median(windows[:, 1]))


def generate_phantom(scenario: str | PhantomConfig = "good_contrast", *, seed: int | None = None,
                     n_frames: int | None = None) -> Phantom:
    """A synthetic MR guidewire scan with its truth, deterministic for a given ``seed``.

    ``scenario`` is a name in :data:`utmr.phantom.SCENARIOS` (``"good_contrast"``,
    ``"low_contrast"``) or a :class:`PhantomConfig`; ``seed`` and ``n_frames`` replace the
    config's when given (``None`` keeps them: seed 0 and 40 frames for the built-in scenarios).
    """
    config = resolve_config(scenario, seed=seed, n_frames=n_frames)
    streams = np.random.SeedSequence([config.seed, STREAM_KEY]).spawn(4)
    rngs = [np.random.default_rng(s) for s in streams]
    scene = _Scene(config, rngs[:3])
    rng_noise = rngs[3]
    frames = np.empty((config.n_frames, config.rows, config.cols), dtype=np.uint16)
    truth = []
    for i in range(config.n_frames):
        t = i * config.frame_interval_s
        image = KSpaceSampler.image(scene.frame_kspace(t))
        frames[i] = to_stored(rician_magnitude(image, config.noise_sigma, rng_noise), config)
        truth.append(scene.truth_at(t, np.abs(image).astype(np.float32)))
    slope = float(config.rescale_slope)
    window = series_window(frames.astype(np.float32) * np.float32(slope))
    return Phantom(
        frames=frames,
        rescale=(slope, 0.0),
        pixel_spacing_mm=(float(config.pixel_spacing_mm[0]), float(config.pixel_spacing_mm[1])),
        frame_interval_s=float(config.frame_interval_s),
        config=config,
        truth=tuple(truth),
        seed_xy=scene.seed_xy,
        lumen_mask=scene.anatomy.lumen_mask,
        artefacts_xy=scene.to_px(np.array([a.centre_mm for a in scene.artefacts]).reshape(-1, 2)),
        artefact_kinds=tuple(a.kind for a in scene.artefacts),
        artefact_reach_mm=np.array([a.reach_mm for a in scene.artefacts]),
        window=window,
    )
