"""Every knob of the synthetic phantom in one frozen dataclass, and the two built-in scenarios.

Units are in the field names (``_mm``, ``_ms``, ``_s``, ``_t``, ``_deg``, ``_hz``, ``_ppm``).
Signal levels (``lumen_signal``, ``noise_sigma``) are in rescaled units, i.e. the values a
reader gets after ``stored * RescaleSlope + RescaleIntercept``.

Image geometry: the vessel runs head-to-feet, which is vertical in the image (rows), so the
longer field of view is along the rows. B0 and the read-out direction are vertical; phase
encoding is horizontal (DICOM ``InPlanePhaseEncodingDirection`` ``ROW``), so motion ghosts are
displaced sideways.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

from utmr.errors import UtmrError

SEQUENCES = ("GR", "SE")
BACKGROUNDS = ("dark", "bright")
MOTIONS = ("push_retract", "stationary")
ARTEFACT_KINDS = ("ostium_bubble", "wall_bubble", "calcification", "clip", "filling_bubble")


@dataclass(frozen=True)
class PhantomConfig:
    """All parameters of one synthetic acquisition (see the module docstring for units)."""

    scenario: str = "good_contrast"
    seed: int = 0

    # matrix and geometry
    rows: int = 192
    cols: int = 132
    pixel_spacing_mm: tuple[float, float] = (1.25, 1.25)
    slice_thickness_mm: float = 8.0
    slice_offset_mm: float = 0.0  # slice centre relative to the vessel's mid-plane (depth)
    oversampling: int = 4  # high-resolution grid = native matrix x oversampling

    # sequence
    sequence: str = "GR"  # "GR" gradient echo or "SE" (turbo) spin echo
    field_strength_t: float = 1.5
    repetition_time_ms: float = 3.8
    echo_time_ms: float = 1.9
    flip_angle_deg: float = 15.0
    echo_train_length: int = 1
    pixel_bandwidth_hz: float = 500.0  # read-out bandwidth per pixel
    dephasing_time_ms: float | None = None  # intra-voxel dephasing time; None: the echo time
    kspace_filter: float = 0.25  # Tukey taper fraction at the k-space edge (0: hard truncation)

    # timing
    n_frames: int = 40
    frame_interval_s: float = 0.5

    # anatomy (diameters, mm)
    aorta_diameter_mm: float = 31.0
    iliac_diameter_mm: float = 19.0
    renal_diameter_mm: float = 6.0
    mesenteric_diameter_mm: float = 7.0
    wall_thickness_mm: float = 1.5  # silicone wall without signal around the lumen

    # signal
    lumen_signal: float = 1150.0
    background: str = "dark"  # "dark" (water phantom in air) or "bright" (tissue-like filling)
    background_ratio: float = 0.03  # background signal / lumen signal
    coil_shading: float = 0.6  # peak-to-peak relative variation of the coil sensitivity
    texture: float = 0.05  # relative amplitude of smooth lumen inhomogeneity
    noise_sigma: float = 28.0  # standard deviation of each of the real and imaginary noise channels
    rescale_slope: float = 1.98485958485958
    bits_stored: int = 12

    # wire and markers
    wire_diameter_mm: float = 0.89
    marker_radius_mm: float = 0.30  # equivalent sphere of a short marker
    tip_marker_radius_mm: float = 0.60  # equivalent sphere of the large tip marker
    marker_susceptibility_ppm: float = 2500.0  # volume susceptibility difference (SI) x 1e6
    tip_marker_offset_mm: float = 1.5  # tip end to the tip marker's centre, along the wire
    short_marker_count: int = 5
    short_marker_spacing_mm: float = 10.0
    long_marker_spacing_mm: float = 30.0
    wire_length_mm: float = 400.0
    wire_depth_amplitude: float = 0.45  # typical out-of-plane excursion / free lumen radius
    wire_sway_mm: float = 0.6  # slow sideways drift of the wire while it moves
    visibility_cnr: float = 5.0  # a marker is visible when its void depth >= this x noise_sigma

    # motion
    motion: str = "push_retract"
    push_amplitude_mm: float = 40.0
    ghosting: bool = True
    ghost_segments: int = 4  # interleaved k-space segments acquired one after the other

    # static dark artefacts that are not markers (see utmr.phantom.artefacts), one per entry
    artefact_kinds: tuple[str, ...] = ("ostium_bubble", "wall_bubble", "wall_bubble", "calcification", "clip")
    bubble_radius_mm: tuple[float, float] = (1.2, 2.0)  # range of the air pockets' sphere radii
    air_susceptibility_ppm: float = 9.4  # air against water
    calcification_susceptibility_ppm: float = -2.0  # calcium deposit against water (diamagnetic)
    clip_radius_mm: float = 1.2  # equivalent sphere of a steel fragment outside the vessel
    clip_susceptibility_ppm: float = 3000.0

    def __post_init__(self) -> None:
        checks = (
            ("rows", self.rows >= 32, "must be >= 32"),
            ("cols", self.cols >= 32, "must be >= 32"),
            ("pixel_spacing_mm", len(self.pixel_spacing_mm) == 2 and min(self.pixel_spacing_mm) > 0,
             "must be two positive numbers (row, col)"),
            ("slice_thickness_mm", self.slice_thickness_mm > 0, "must be positive"),
            ("oversampling", self.oversampling >= 2, "must be >= 2"),
            ("sequence", self.sequence in SEQUENCES, f"must be one of {SEQUENCES}"),
            ("field_strength_t", self.field_strength_t > 0, "must be positive"),
            ("echo_time_ms", self.echo_time_ms > 0, "must be positive"),
            ("pixel_bandwidth_hz", self.pixel_bandwidth_hz > 0, "must be positive"),
            ("kspace_filter", 0.0 <= self.kspace_filter < 1.0, "must be in [0, 1)"),
            ("n_frames", self.n_frames >= 1, "must be >= 1"),
            ("frame_interval_s", self.frame_interval_s > 0, "must be positive"),
            ("background", self.background in BACKGROUNDS, f"must be one of {BACKGROUNDS}"),
            ("noise_sigma", self.noise_sigma >= 0, "must be >= 0"),
            ("lumen_signal", self.lumen_signal > 0, "must be positive"),
            ("rescale_slope", self.rescale_slope > 0, "must be positive"),
            ("bits_stored", 8 <= self.bits_stored <= 16, "must be in 8..16"),
            ("short_marker_count", self.short_marker_count >= 0, "must be >= 0"),
            ("short_marker_spacing_mm", self.short_marker_spacing_mm > 0, "must be positive"),
            ("long_marker_spacing_mm", self.long_marker_spacing_mm > 0, "must be positive"),
            ("motion", self.motion in MOTIONS, f"must be one of {MOTIONS}"),
            ("ghost_segments", self.ghost_segments >= 1, "must be >= 1"),
            ("artefact_kinds", all(k in ARTEFACT_KINDS for k in self.artefact_kinds),
             f"must hold only {', '.join(ARTEFACT_KINDS)}"),
            ("bubble_radius_mm", len(self.bubble_radius_mm) == 2 and 0 < self.bubble_radius_mm[0] <= self.bubble_radius_mm[1],
             "must be a (low, high) pair of positive radii"),
            ("clip_radius_mm", self.clip_radius_mm > 0, "must be positive"),
        )
        for name, ok, rule in checks:
            if not ok:
                raise UtmrError(f"phantom config {self.scenario!r}: {name} {rule}, got {getattr(self, name)!r}")

    @property
    def field_of_view_mm(self) -> tuple[float, float]:
        """``(rows x row spacing, cols x col spacing)`` in mm."""
        return self.rows * self.pixel_spacing_mm[0], self.cols * self.pixel_spacing_mm[1]

    @property
    def dephasing_ms(self) -> float:
        """Time over which off-resonance dephases spins within a voxel (ms)."""
        return self.echo_time_ms if self.dephasing_time_ms is None else self.dephasing_time_ms

    def with_changes(self, **changes) -> "PhantomConfig":
        """A copy with some fields changed (names checked)."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise UtmrError(f"phantom config: unknown field(s) {', '.join(unknown)}")
        return replace(self, **changes)


SCENARIOS: dict[str, PhantomConfig] = {
    # Real-time gradient echo: thin slice, dark water-phantom background, clear marker voids,
    # interleaved segments so the moving wire ghosts sideways.
    "good_contrast": PhantomConfig(),
    # Thick-slab turbo spin echo: 20 mm slice dilutes each void, the refocusing pulse removes
    # most dephasing, and the tissue-like filling is nearly as bright as the lumen.
    "low_contrast": PhantomConfig(
        scenario="low_contrast",
        rows=208,
        cols=156,
        pixel_spacing_mm=(1.346, 1.346),
        slice_thickness_mm=20.0,
        sequence="SE",
        field_strength_t=3.0,
        repetition_time_ms=536.0,
        echo_time_ms=35.0,
        flip_angle_deg=90.0,
        echo_train_length=43,
        pixel_bandwidth_hz=510.0,
        dephasing_time_ms=1.0,
        background="bright",
        background_ratio=0.72,
        coil_shading=0.4,
        noise_sigma=30.0,
        marker_radius_mm=0.30,
        tip_marker_radius_mm=0.60,
        wire_depth_amplitude=0.35,
        push_amplitude_mm=30.0,
        ghosting=False,
        wire_sway_mm=0.4,
        visibility_cnr=3.5,
        artefact_kinds=("ostium_bubble", "wall_bubble", "calcification", "clip", "filling_bubble",
                        "filling_bubble"),
    ),
}


def resolve_config(scenario: str | PhantomConfig, *, seed: int | None = None,
                   n_frames: int | None = None) -> PhantomConfig:
    """The config for a scenario name or a config, with ``seed`` / ``n_frames`` replaced if given."""
    if isinstance(scenario, PhantomConfig):
        config = scenario
    else:
        if scenario not in SCENARIOS:
            raise UtmrError(f"phantom scenario {scenario!r}: unknown; choose one of {', '.join(SCENARIOS)}")
        config = SCENARIOS[scenario]
    changes = {}
    if seed is not None:
        changes["seed"] = int(seed)
    if n_frames is not None:
        changes["n_frames"] = int(n_frames)
    return config.with_changes(**changes) if changes else config
