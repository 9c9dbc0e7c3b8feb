"""The guidewire: a smooth 3-D curve inside the lumen, its marker pattern and its motion.

The wire enters from the bottom of the field of view through one iliac artery and runs up into
the aorta. Its track is the vessel path plus a smooth sideways offset (sometimes lying against
the wall) and a smooth out-of-plane offset (so markers leave the slice). Pushing and retracting
slides the wire along its track; while it moves, a slow sideways sway changes its shape a
little. Positions are millimetres in the image plane (origin at the centre of the top-left
native pixel, y down) and depth ``z`` in mm from the vessel mid-plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from utmr.phantom.anatomy import Anatomy, resample
from utmr.phantom.config import PhantomConfig

TRACK_STEP_MM = 0.5


def marker_offsets_mm(config: PhantomConfig) -> np.ndarray:
    """Arc length (mm) from the wire's tip end to each marker's centre; index 0 is the tip marker."""
    offsets = [config.tip_marker_offset_mm]
    offsets += [config.tip_marker_offset_mm + config.short_marker_spacing_mm * (k + 1)
                for k in range(config.short_marker_count)]
    last = offsets[-1]
    while last + config.long_marker_spacing_mm <= config.wire_length_mm:
        last += config.long_marker_spacing_mm
        offsets.append(last)
    return np.asarray(offsets)


def _soft_clip(g: np.ndarray, power: float = 12.0) -> np.ndarray:
    """A smooth clip of ``g`` into [-1, 1]: near-linear inside, flat (touching) beyond +-1."""
    return g / (1.0 + np.abs(g) ** power) ** (1.0 / power)


def _smooth_random(u: np.ndarray, rng: np.random.Generator, amplitudes, wavelengths) -> np.ndarray:
    g = np.zeros_like(u)
    for amplitude, (lo, hi) in zip(amplitudes, wavelengths):
        g += amplitude * np.sin(2 * np.pi * u / rng.uniform(lo, hi) + rng.uniform(0, 2 * np.pi))
    return g


@dataclass(frozen=True)
class WireTrack:
    """The wire's path: samples along the vessel path ``u`` (entry at the bottom, 0.5 mm apart)."""

    centre: np.ndarray  # (m, 2) vessel path, mm
    normal: np.ndarray  # (m, 2) unit in-plane normal of the path
    lateral: np.ndarray  # (m,) sideways offset of the wire from the path, mm
    depth: np.ndarray  # (m,) out-of-plane offset, mm
    sway_room: np.ndarray  # (m,) free sideways room kept for the sway, mm
    arc: np.ndarray  # (m,) cumulative 3-D arc length of the wire along the track, mm
    sway_mm: float
    sway_period_s: float
    sway_wavelength_mm: float
    sway_phase: float

    def positions(self, arc_mm: np.ndarray, t_s: float, handling: float) -> tuple[np.ndarray, np.ndarray]:
        """In-plane ``(k, 2)`` mm and depth ``(k,)`` mm of the wire points ``arc_mm`` along it at ``t_s``.

        ``handling`` (0..1) scales the sideways sway, which only happens while the wire is handled.
        """
        arc_mm = np.asarray(arc_mm, dtype=float)
        idx = np.interp(arc_mm, self.arc, np.arange(len(self.arc)))
        u = idx * TRACK_STEP_MM
        lo = np.clip(np.floor(idx).astype(int), 0, len(self.arc) - 2)
        w = (idx - lo)[:, None]

        def lerp(a):
            a2 = a if a.ndim == 2 else a[:, None]
            out = a2[lo] * (1 - w) + a2[lo + 1] * w
            return out if a.ndim == 2 else out[:, 0]

        sway = handling * self.sway_mm * np.sin(2 * np.pi * (t_s / self.sway_period_s + u / self.sway_wavelength_mm)
                                               + self.sway_phase)
        sway = np.clip(sway, -lerp(self.sway_room), lerp(self.sway_room))
        normal = lerp(self.normal)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        xy = lerp(self.centre) + (lerp(self.lateral) + sway)[:, None] * normal
        return xy, lerp(self.depth)


def _vessel_path(anatomy: Anatomy, side: str) -> np.ndarray:
    """The centreline from the bottom of one iliac artery up through the bifurcation into the aorta."""
    aorta = anatomy.vessels.tube("aorta").xy
    iliac = anatomy.vessels.tube(f"iliac_{side}").xy[::-1]
    join_y = aorta[-1, 1] + 6.0
    lower = iliac[iliac[:, 1] > join_y]
    upper = aorta[::-1]
    upper = upper[upper[:, 1] < lower[-1, 1] - 8.0]
    path = resample(np.concatenate([lower, upper]), 1.0)
    path = np.stack([gaussian_filter1d(path[:, 0], 8.0, mode="nearest"),
                     gaussian_filter1d(path[:, 1], 8.0, mode="nearest")], axis=1)
    return resample(path, TRACK_STEP_MM)


def build_track(config: PhantomConfig, anatomy: Anatomy, rng: np.random.Generator) -> WireTrack:
    """A smooth wire track through the lumen, touching the wall here and there."""
    side = "right" if rng.random() < 0.5 else "left"
    centre = _vessel_path(anatomy, side)
    tangent = np.gradient(centre, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    u = np.arange(len(centre)) * TRACK_STEP_MM

    clearance = anatomy.wall_distance_mm(centre)
    clearance = np.minimum(clearance, gaussian_filter1d(clearance, 6.0 / TRACK_STEP_MM, mode="nearest"))
    wire_r = config.wire_diameter_mm / 2.0
    sway = config.wire_sway_mm if config.motion != "stationary" else 0.0
    room = np.clip(clearance - wire_r - 0.1, 0.0, None)
    alpha = _soft_clip(_smooth_random(u, rng, (0.7, 0.45, 0.25), ((90, 160), (40, 80), (20, 40))))
    lateral = alpha * room
    beta = _soft_clip(config.wire_depth_amplitude * _smooth_random(u, rng, (1.0, 0.6), ((90, 180), (35, 70))))
    depth = beta * np.sqrt(np.clip(room**2 - lateral**2, 0.0, None))

    xy = centre + lateral[:, None] * normal
    _, half_depth, _ = anatomy.vessels.evaluate(xy[:, 0], xy[:, 1])
    limit = np.clip(half_depth - wire_r, 0.0, None)
    depth = np.clip(depth, -limit, limit)
    depth = gaussian_filter1d(depth, 2.0 / TRACK_STEP_MM, mode="nearest")
    depth = np.clip(depth, -limit, limit)

    points = np.column_stack([xy, depth])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    sway_room = np.clip(room - np.abs(lateral), 0.0, None)
    return WireTrack(
        centre=centre,
        normal=normal,
        lateral=lateral,
        depth=depth + 0.0,
        sway_room=sway_room,
        arc=arc,
        sway_mm=sway,
        sway_period_s=float(rng.uniform(5.0, 9.0)),
        sway_wavelength_mm=float(rng.uniform(80.0, 160.0)),
        sway_phase=float(rng.uniform(0, 2 * np.pi)),
    )


def _smoothstep(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    s = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True)
class WireMotion:
    """Where the tip is along the track over time: hold, push, hold, retract, hold.

    ``phases`` are the start and end of the push and of the retraction as fractions of the
    recording's duration.
    """

    start_mm: float  # tip's arc length along the track at rest
    amplitude_mm: float
    phases: tuple[float, float, float, float]
    duration_s: float

    def tip_arc_mm(self, t_s: np.ndarray) -> np.ndarray:
        """Arc length (mm) of the tip along the track at times ``t_s``."""
        x = np.asarray(t_s, dtype=float) / self.duration_s
        a, b, c, d = self.phases
        return self.start_mm + self.amplitude_mm * (_smoothstep(x, a, b) - _smoothstep(x, c, d))

    def handling(self, t_s: float) -> float:
        """0..1: how much the wire is being handled (pushed or pulled, or just about to be)."""
        if self.amplitude_mm <= 0:
            return 0.0
        x = t_s / self.duration_s
        a, b, c, d = self.phases
        edge = 0.04
        push = _smoothstep(x, a - edge, a) * (1.0 - _smoothstep(x, b, b + edge))
        pull = _smoothstep(x, c - edge, c) * (1.0 - _smoothstep(x, d, d + edge))
        return float(np.clip(push + pull, 0.0, 1.0))


def build_motion(config: PhantomConfig, track: WireTrack, bifurcation_y_mm: float,
                 rng: np.random.Generator) -> WireMotion:
    """Start the tip in the lower aorta, above the bifurcation; push it up by the amplitude and back."""
    target_y = bifurcation_y_mm * rng.uniform(0.55, 0.68)
    in_view = track.centre[:, 1] < config.field_of_view_mm[0]
    start_index = int(np.argmin(np.abs(track.centre[:, 1] - target_y) + 1e3 * ~in_view))
    start = float(track.arc[start_index])
    amplitude = config.push_amplitude_mm if config.motion == "push_retract" else 0.0
    amplitude = float(np.clip(amplitude, 0.0, track.arc[-1] - start - 20.0))
    phases = np.sort(np.array([0.12, 0.40, 0.55, 0.85]) + rng.uniform(-0.04, 0.04, 4))
    return WireMotion(start_mm=start, amplitude_mm=amplitude, phases=tuple(float(p) for p in phases),
                      duration_s=config.n_frames * config.frame_interval_s)
