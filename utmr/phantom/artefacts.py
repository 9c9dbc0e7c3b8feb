"""Static dark artefacts of a real vessel phantom that are not markers.

A silicone vessel phantom shows dark things that never move: air trapped when it was filled,
defects of its wall and metal near it. They are not marker-like voids floating in the lumen:
they sit on the wall (partly outside the lumen, so the bright lumen's edge is notched) or
outside the lumen, and most are larger or longer than a marker's void. Each artefact is a
union of spheres modelled like the markers (:mod:`utmr.phantom.voids`: no signal inside a
sphere, the dipole field of its susceptibility difference dephasing and shifting the signal
around it), so blooming, read-out shift, partial volume through the slice and Gibbs ringing come
from the same physics as the markers'. Kinds (``PhantomConfig.artefact_kinds``):

``ostium_bubble``
    An air bubble stuck in the ostium of a side branch (renal or mesenteric): radius 0.8-0.95 of
    the branch's, floating against the branch's upper (+z) wall, its centre 0.5-2 mm into the
    branch beyond the aortic wall. The branch's mouth goes dark and the aorta's edge is notched.
``wall_bubble``
    A flat air pocket caught in a seam of the aortic or iliac wall (a two-part mould leaves its
    seams along the side walls, in the coronal mid-plane): 2-4 overlapping spheres of
    ``bubble_radius_mm`` along the wall in 2-3 layers through the depth, their centres 0.4-0.9
    radius inside the lumen, so part of the pocket lies in the wall line; a dark notch 3-8 mm
    long and 1.5-4 mm deep in the lumen's edge.
``calcification``
    A calcified-plaque-like wall defect: 3-6 spheres of 1.0-1.5 mm of diamagnetic material
    along the wall in 3 layers through the depth, their centres within 0.4 radius inside the
    wall line: a shallow notch 5-12 mm long, protruding 1-2 mm into the lumen, with little
    blooming.
``clip``
    A steel fragment (a clip or a connector's spring) 0-1 mm outside the outer wall: its
    susceptibility void blooms across the wall into the lumen's edge, longest along B0 (the
    vessel's direction) and larger than any marker's.
``filling_bubble``
    (bright, tissue-like filling only) an air bubble in the filling, 4-25 mm outside the vessel.

Placement (deterministic for the phantom's seed): on the walls of the aorta and the iliac
arteries away from side branches and from the bifurcation, inside the view with a margin,
at least 12 mm from the seed point, apart from each other, and clear of the wire: the track the
markers travel stays at least :data:`WIRE_CLEARANCE_MM` (plus the wire's sway) outside the
dark void of each of its spheres (:func:`~utmr.phantom.voids.void_reach_mm`), so no marker's
void merges with one. The first artefact of each kind on the wall is
put where that track comes within :data:`NEAR_WIRE_MM` more, so markers pass close by it.
Coordinates are millimetres in the image plane (origin at the centre of the top-left native
pixel, y down); depths are mm from the vessels' mid-plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from utmr.phantom.anatomy import Anatomy
from utmr.phantom.config import PhantomConfig
from utmr.phantom.voids import void_reach_mm

WALL_KINDS = ("wall_bubble", "calcification", "clip")
WIRE_CLEARANCE_MM = 3.0  # the markers' track to an artefact's void, at least (plus the sway)
NEAR_WIRE_MM = 4.0  # ... and at most this much more for the first artefact of a wall kind
SEED_CLEARANCE_MM = 12.0
APART_MM = 5.0  # between the voids of two artefacts
FOV_MARGIN = 0.05  # fraction of the field of view kept free at each border
WALL_STEP_MM = 0.25


@dataclass(frozen=True)
class Artefact:
    """One static artefact: spheres of one ``radius_mm`` and ``susceptibility_ppm`` whose voids
    are dark out to ``void_mm`` from each centre (:func:`~utmr.phantom.voids.void_reach_mm`)."""

    kind: str
    centres_mm: np.ndarray  # (k, 2) in-plane sphere centres
    depths_mm: np.ndarray  # (k,) from the vessels' mid-plane
    radius_mm: float
    susceptibility_ppm: float
    void_mm: float

    @property
    def centre_mm(self) -> np.ndarray:
        """(2,) mean of the sphere centres."""
        return self.centres_mm.mean(axis=0)

    @property
    def reach_mm(self) -> float:
        """Distance from :attr:`centre_mm` to the farthest edge of the artefact's void (in-plane)."""
        return float(np.hypot(*(self.centres_mm - self.centre_mm).T).max() + self.void_mm)


@dataclass(frozen=True)
class _Wall:
    """Points on the lumen wall of the aorta and iliacs, ``WALL_STEP_MM`` apart along each side."""

    xy: np.ndarray  # (p, 2)
    inward: np.ndarray  # (p, 2) unit normal into the lumen
    run: np.ndarray  # (p,) id of the run of consecutive points the point belongs to


def _wall_points(anatomy: Anatomy, config: PhantomConfig) -> _Wall:
    """Wall points of the main vessels where the wall is that tube's alone (not a junction)."""
    vessels = anatomy.vessels
    branches = [t for t in vessels.tubes if t.name not in ("aorta", "iliac_right", "iliac_left")]
    branch_tree = cKDTree(np.concatenate([t.xy for t in branches]))
    branch_reach = max(float(t.radius.max()) for t in branches) + 6.0
    height, width = config.field_of_view_mm
    xs, inward, runs = [], [], []
    run_id = 0
    for tube in (vessels.tube("aorta"), vessels.tube("iliac_right"), vessels.tube("iliac_left")):
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(tube.xy, axis=0).T))])
        s = np.arange(0.0, arc[-1], WALL_STEP_MM)
        centre = np.stack([np.interp(s, arc, tube.xy[:, 0]), np.interp(s, arc, tube.xy[:, 1])], axis=1)
        radius = np.interp(s, arc, tube.radius)
        tangent = np.gradient(centre, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
        normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
        for side in (-1.0, 1.0):
            xy = centre + side * radius[:, None] * normal
            q, _, _ = vessels.evaluate(xy[:, 0], xy[:, 1])
            near_branch, _ = branch_tree.query(xy)
            ok = ((np.abs(q) < 0.05) & (near_branch > branch_reach)
                  & (xy[:, 0] > FOV_MARGIN * width) & (xy[:, 0] < (1 - FOV_MARGIN) * width)
                  & (xy[:, 1] > FOV_MARGIN * height) & (xy[:, 1] < (1 - FOV_MARGIN) * height))
            breaks = np.concatenate([[True], ~ok[:-1] | ~ok[1:]])
            ids = run_id + np.cumsum(breaks)
            run_id = int(ids[-1]) + 1
            xs.append(xy[ok])
            inward.append(-side * normal[ok])
            runs.append(ids[ok])
    return _Wall(np.concatenate(xs), np.concatenate(inward), np.concatenate(runs))


def _along_wall(wall: _Wall, index: int, count: int, spacing_steps: int) -> np.ndarray | None:
    """Indices of ``count`` wall points ``spacing_steps`` apart centred on ``index``, on one run."""
    picks = index + np.arange(count) * spacing_steps - ((count - 1) * spacing_steps) // 2
    if picks.min() < 0 or picks.max() >= len(wall.xy) or np.any(wall.run[picks] != wall.run[index]):
        return None
    return picks


class _Placer:
    """Keeps the placed artefacts and checks a new one against seed, wire and the others."""

    def __init__(self, config: PhantomConfig, anatomy: Anatomy, wire_xy_mm: np.ndarray, seed_mm: np.ndarray):
        self.config = config
        self.anatomy = anatomy
        self.wire = cKDTree(wire_xy_mm)
        self.sway = config.wire_sway_mm if config.motion != "stationary" else 0.0
        self.seed_mm = np.asarray(seed_mm, float)
        self.placed: list[Artefact] = []

    def wire_gap(self, artefact: Artefact) -> float:
        """Closest approach of the markers' track to the artefact's void (mm), sway included."""
        d, _ = self.wire.query(artefact.centres_mm)
        return float((d - artefact.void_mm).min()) - self.sway

    def fits(self, artefact: Artefact, near: bool) -> bool:
        if artefact.kind in ("clip", "filling_bubble"):
            q, _, _ = self.anatomy.vessels.evaluate(artefact.centres_mm[:, 0], artefact.centres_mm[:, 1])
            if np.any(q > -self.config.wall_thickness_mm - artefact.radius_mm):
                return False
        gap = self.wire_gap(artefact)
        if gap < WIRE_CLEARANCE_MM or (near and gap > WIRE_CLEARANCE_MM + NEAR_WIRE_MM):
            return False
        if np.hypot(*(artefact.centre_mm - self.seed_mm)) < SEED_CLEARANCE_MM + artefact.reach_mm:
            return False
        return all(np.hypot(*(artefact.centre_mm - a.centre_mm)) > artefact.reach_mm + a.reach_mm + APART_MM
                   for a in self.placed)


def _z(config: PhantomConfig, rng: np.random.Generator, limit_mm: float) -> float:
    return config.slice_offset_mm + float(rng.uniform(-1.0, 1.0)) * min(limit_mm, config.slice_thickness_mm / 4.0)


def _wall_artefact(kind: str, config: PhantomConfig, wall: _Wall, index: int,
                   rng: np.random.Generator) -> Artefact | None:
    """A wall artefact of ``kind`` on the wall around wall point ``index`` (None: no room)."""
    if kind == "wall_bubble":
        radius = float(rng.uniform(*config.bubble_radius_mm))
        along, layers = int(rng.integers(2, 5)), int(rng.integers(2, 4))
        inside = rng.uniform(0.4, 0.9) * radius  # sphere centres to the wall line, into the lumen
        spacing, ppm = 0.9 * radius, config.air_susceptibility_ppm
    elif kind == "calcification":
        radius = float(rng.uniform(1.0, 1.5))
        along, layers = int(rng.integers(3, 7)), 3
        inside = rng.uniform(0.0, 0.4) * radius
        spacing, ppm = 1.2 * radius, config.calcification_susceptibility_ppm
    else:  # clip
        radius = config.clip_radius_mm
        along, layers = 1, 1
        inside = -(config.wall_thickness_mm + rng.uniform(0.0, 1.0) + radius)
        spacing, ppm = 1.0, config.clip_susceptibility_ppm
    picks = _along_wall(wall, index, along, max(int(round(spacing / WALL_STEP_MM)), 1))
    if picks is None:
        return None
    centres = wall.xy[picks] + inside * wall.inward[picks]
    z0 = _z(config, rng, 1.0)
    depths = z0 + (np.arange(layers) - (layers - 1) / 2.0) * spacing * 1.3
    return Artefact(kind, np.repeat(centres, layers, axis=0), np.tile(depths, along), radius, ppm,
                    void_reach_mm(radius, ppm, config))


def _ostium_bubble(config: PhantomConfig, anatomy: Anatomy, rng: np.random.Generator) -> list[Artefact]:
    """One candidate bubble per side branch, in random order."""
    aorta = anatomy.vessels.tube("aorta")
    aorta_tree = cKDTree(aorta.xy)
    height, width = config.field_of_view_mm
    out = []
    tubes = [t for t in anatomy.vessels.tubes if t.name not in ("aorta", "iliac_right", "iliac_left")]
    for k in rng.permutation(len(tubes)):
        tube = tubes[int(k)]
        d, j = aorta_tree.query(tube.xy)
        beyond = d - aorta.radius[j]  # distance of the branch's centreline past the aortic wall
        into = rng.uniform(0.0, 1.5)
        i = int(np.argmax(beyond >= into))
        if beyond[i] < into:
            continue
        centre = tube.xy[i]
        if not (FOV_MARGIN * width < centre[0] < (1 - FOV_MARGIN) * width
                and FOV_MARGIN * height < centre[1] < (1 - FOV_MARGIN) * height):
            continue
        branch_r = float(tube.radius[i])
        radius = float(rng.uniform(0.8, 0.95)) * branch_r
        depth = branch_r - radius  # floating against the branch's upper wall
        ppm = config.air_susceptibility_ppm
        out.append(Artefact("ostium_bubble", centre[None, :].copy(), np.array([depth]), radius, ppm,
                            void_reach_mm(radius, ppm, config)))
    return out


def _filling_bubbles(config: PhantomConfig, anatomy: Anatomy, rng: np.random.Generator) -> list[Artefact]:
    """Candidate air bubbles in the filling around the vessels, in random order."""
    height, width = config.field_of_view_mm
    step = 2.0
    gx, gy = np.meshgrid(np.arange(FOV_MARGIN * width, (1 - FOV_MARGIN) * width, step),
                         np.arange(FOV_MARGIN * height, (1 - FOV_MARGIN) * height, step))
    xy = np.stack([gx.ravel(), gy.ravel()], axis=1)
    q, _, _ = anatomy.vessels.evaluate(xy[:, 0], xy[:, 1])
    pool = xy[(q < -config.wall_thickness_mm - 4.0) & (q > -25.0)]
    out = []
    for i in rng.permutation(len(pool))[:200]:
        radius = float(rng.uniform(*config.bubble_radius_mm)) * 1.25
        ppm = config.air_susceptibility_ppm
        out.append(Artefact("filling_bubble", pool[int(i)][None, :].copy(), np.array([_z(config, rng, 3.0)]),
                            radius, ppm, void_reach_mm(radius, ppm, config)))
    return out


def place_artefacts(config: PhantomConfig, anatomy: Anatomy, wire_xy_mm: np.ndarray, seed_mm: np.ndarray,
                    rng: np.random.Generator) -> list[Artefact]:
    """The artefacts of ``config.artefact_kinds`` placed as the module docstring says.

    ``wire_xy_mm`` (w, 2) is the in-plane track the markers travel during the recording,
    ``seed_mm`` the seed point. An artefact for which no place fits is left out.
    """
    placer = _Placer(config, anatomy, wire_xy_mm, seed_mm)
    wall = _wall_points(anatomy, config)
    near_done: set[str] = set()
    for kind in config.artefact_kinds:
        if kind == "ostium_bubble":
            candidates = _ostium_bubble(config, anatomy, rng)
        elif kind == "filling_bubble":
            candidates = _filling_bubbles(config, anatomy, rng) if config.background == "bright" else []
        else:
            candidates = (a for i in rng.permutation(len(wall.xy))
                          if (a := _wall_artefact(kind, config, wall, int(i), rng)) is not None)
        candidates = list(candidates)
        near = kind in WALL_KINDS and kind not in near_done
        chosen = next((a for a in candidates if placer.fits(a, near)), None)
        if chosen is None and near:
            chosen = next((a for a in candidates if placer.fits(a, False)), None)
        if chosen is not None:
            placer.placed.append(chosen)
            if near:
                near_done.add(kind)
    return placer.placed
