"""The processing chain: the enabled stages, in order, on one frame, with a cache.

:class:`Chain` runs the stages of :data:`~utmr.pipeline.schema.SCHEMA` on a 2-D uint8 frame
(``scan.display(i)``, the series window) and returns a :class:`~utmr.pipeline.result.FrameResult`.

Data flow::

    input -> slicing -> filter -> edges -> morphology -> mask (flood fill from the seed)
    (filter .. mask only in a search window around the previous frame's fill when
    ``mask.window_px`` says so, see :mod:`.search_window`)
    (the fill grown into the bright rim is the vessel the wall distances and tip angle use;
    candidates are searched in and near the fill itself)
    mask.apply_to image (input | sliced | filtered) + mask -> masked -> second_pass (its
        low-pass only over the mask's bounding box: outside it the masked image is constant)
    second_pass -> templates (in the mask's bounding box, kept inside the vessel), blobs (in
        the fill), dog (the difference-of-Gaussians voids, on the second pass or the input
        frame, in the fill grown by the stage's own rim growth and margin; off by default)
    input + the previous frames (carried by the previous frame's Track) -> motion (voids that
        were not there before, in and near the fill; off by default)
    -> grouping (also drops markers the motion stage sees staying put)
    -> tracking (the previous frame's Track as a prior; off by default)
    -> wire -> walls -> tip -> risk

A switched-off stage passes its input through (the mask stage passes the ``apply_to`` image
through unmasked, and gives no mask; candidates are then searched in the whole frame). When the
mask stage is on but finds no mask, no candidates are searched. A stage that cannot run (no
seed, too few markers, no mask) records why in ``FrameResult.reasons`` and the stages after it
that need its result say so too; the chain does not raise on a frame it can read.

Caching: each stage's output is kept under a key made of its own parameters and the keys of the
stage outputs it reads (the input frame's key is two checksums of its pixels, CRC-32 and
Adler-32, and its shape), so when only a
downstream parameter changes, the upstream outputs are reused as they are (the same array
objects). Only the last output of each stage is kept. A :class:`Chain` is not thread-safe: use
one per thread.

:func:`detect_scan` runs a chain over every frame of a scan and gives a detections
:class:`~utmr.points.PointsFile` (used by ``utmr detect`` and the workbench).
"""

from __future__ import annotations

import collections
import os
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from utmr.errors import UtmrError
from utmr.pipeline import (dog, grouping, markers, motion, risk, search_window, subpixel, tip_angle, tracking, walls,
                           wire)
from utmr.pipeline.edges import canny_edges
from utmr.pipeline.fft_filter import fft_gaussian_lowpass, filter_spectrum, lowpass_in_box
from utmr.pipeline.morphology import apply_morphology
from utmr.pipeline.params import Params
from utmr.pipeline.result import FrameResult, LazyImages, draw_candidates, draw_markers, spectrum_image
from utmr.pipeline.schema import STAGE_NAMES
from utmr.pipeline.slicing import gray_slice
from utmr.pipeline.vessel_mask import apply_mask, auto_seed, flood_fill_mask, grow_into_bright

OFF = "switched off"
UNKNOWN_RGB = (160, 160, 160)
"""Colour of the wire in the overlay where its wall distance is unknown (no mask, risk off)."""


class Cancelled(UtmrError):
    """:func:`detect_scan` was cancelled through its ``cancel`` callback."""


@dataclass(frozen=True)
class _Out:
    """One stage's output: ``value`` (stage-specific) and ``reason`` if it did not run."""

    value: Any
    reason: str | None = None


@dataclass(frozen=True)
class _MaskOut:
    """The mask stage's output: ``mask`` the fill (where candidates are searched, and what the
    ``masked`` image keeps), ``lumen`` the fill grown into the bright rim along the wall (the
    vessel the wall distances and the tip angle measure; ``mask`` itself without growth),
    ``bbox`` the fill's bounding box, ``window`` the search window stages 2-5 ran in (None: the
    whole frame), ``front`` the filter's, edges' and morphology's outputs on the whole frame
    when the fill in the window was not trusted and they ran again (else None)."""

    masked: np.ndarray
    mask: np.ndarray | None
    seed_xy: tuple[float, float] | None
    seed_source: str | None
    bbox: tuple[int, int, int, int] | None
    lumen: np.ndarray | None = None
    window: tuple[int, int, int, int] | None = None
    front: tuple[_Out, _Out, _Out] | None = None


@dataclass(frozen=True)
class _WireOut:
    """The wire (or ``None``) and the indices of the markers kept (the main chain): those on the
    fitted wire first, from the tip, then the others."""

    fitted: wire.Wire | None
    selected: np.ndarray


@dataclass(frozen=True)
class _WallsOut:
    walls: walls.WallDistance
    min_index: int | None


def _identity_slicing(s) -> bool:
    """Whether the slicing parameters ``s`` leave every gray level as it is (no offset, no
    boost, no equalisation): the stage then passes its input on without a copy (stages never
    write into their inputs)."""
    return s["offset"] == 0 and s["boost"] == 0 and not s["equalize"]


def _needs(stage: str, what: str) -> str:
    return f"needs {what}, which the {stage} stage did not give"


class Chain:
    """The processing chain for one set of :class:`Params` (changeable with :meth:`run`'s
    ``params``), with a per-stage cache (``cache=False`` recomputes every stage each run).
    ``clock`` (seconds) times the stages: wall-clock by default, ``time.thread_time`` for the
    thread's CPU time (steadier on a shared machine)."""

    def __init__(self, params: Params | None = None, *, cache: bool = True,
                 clock: Callable[[], float] = time.perf_counter):
        self.params = Params.defaults() if params is None else params
        self.cache = cache
        self.clock = clock
        self.calls: collections.Counter[str] = collections.Counter()
        self._outputs: dict[str, tuple[Any, _Out]] = {}
        self._templates: dict[tuple, np.ndarray | str] = {}

    def clear_cache(self) -> None:
        """Forget every kept stage output (and the loaded template images)."""
        self._outputs.clear()
        self._templates.clear()

    def run(self, image: np.ndarray, *, spacing_mm: tuple[float, float] = (1.0, 1.0), seed_xy=None,
            frame_index: int | None = None, params: Params | None = None,
            previous: tracking.Track | None = None) -> FrameResult:
        """Run the chain on a 2-D uint8 ``image`` with pixel spacing ``spacing_mm`` (row, col)
        in mm. ``seed_xy`` ([x, y] px) overrides the preset's seed; ``params``, when given,
        replaces the chain's parameters from now on. ``previous`` is the previous frame's
        ``FrameResult.track``: the tracking stage's prior and the motion stage's recent frames;
        it is ignored unless both frame indices are known and this one is the next."""
        clock = self.clock
        t_start = clock()
        if params is not None:
            self.params = params
        p = self.params
        image = np.asarray(image)
        if image.ndim != 2 or image.dtype != np.uint8:
            raise TypeError(f"the chain needs a 2-D uint8 frame, got {image.dtype} {image.shape}")
        image = np.ascontiguousarray(image)
        spacing = (float(spacing_mm[0]), float(spacing_mm[1]))
        seed_arg = None if seed_xy is None else (float(seed_xy[0]), float(seed_xy[1]))
        if previous is not None and (frame_index is None or previous.frame_index is None
                                     or frame_index != previous.frame_index + 1):
            previous = None
        outs: dict[str, _Out] = {"input": _Out(image)}
        keys: dict[str, Any] = {"input": (zlib.crc32(image), zlib.adler32(image), image.shape) if self.cache else None}
        timings: dict[str, float] = {}
        cached: set[str] = set()

        def step(name: str, inputs: tuple[str, ...], extra: Any, fn: Callable[[], _Out]) -> _Out:
            # a computed stage's time runs from the previous stage boundary (one clock reading per stage)
            nonlocal boundary
            key = None
            if self.cache:
                key = (name, p.stage_key(name), tuple(keys[i] for i in inputs), extra)
                kept = self._outputs.get(name)
                if kept is not None and kept[0] == key:
                    # The kept key object goes downstream, so later comparisons stop at identity.
                    keys[name] = kept[0]
                    outs[name] = kept[1]
                    timings[name] = 0.0
                    cached.add(name)
                    boundary = clock()
                    return kept[1]
                keys[name] = key
            out = fn()
            now = clock()
            timings[name] = (now - boundary) * 1000.0
            boundary = now
            self.calls[name] += 1
            outs[name] = out
            if self.cache:
                self._outputs[name] = (key, out)
            return out

        window = self._window(p, previous, seed_arg, image.shape)
        boundary = clock()
        step("slicing", ("input",), None, lambda: self._slicing(p, image))
        step("filter", ("slicing",), window, lambda: self._filter(p, outs["slicing"].value, window))
        step("edges", ("filter",), window, lambda: self._edges(p, outs["filter"].value[0], window))
        step("morphology", ("edges",), window, lambda: self._morphology(p, outs["edges"].value, window))
        step("mask", ("input", "slicing", "filter", "morphology"), (seed_arg, p.enabled("edges"), window),
             lambda: self._mask(p, outs, seed_arg, window))
        step("second_pass", ("mask",), None, lambda: self._second_pass(p, outs["mask"].value))
        template_state = self._template_state(p) if p.enabled("templates") else None
        step("templates", ("second_pass", "mask"), template_state,
             lambda: self._match(p, outs["second_pass"].value, outs["mask"].value, template_state))
        step("blobs", ("second_pass", "mask"), None,
             lambda: self._blobs(p, outs["second_pass"].value, outs["mask"].value))
        dog_image = "input" if p["dog"]["image"] == "input" else "second_pass"
        step("dog", (dog_image, "mask"), None,
             lambda: self._dog(p, outs[dog_image].value, outs["mask"].value))
        step("motion", ("input", "mask"), None if previous is None else previous.recent_ids,
             lambda: self._motion(p, image, outs["mask"].value, previous))
        step("grouping", ("input", "mask", "templates", "blobs", "dog", "motion"), spacing,
             lambda: self._grouping(p, outs, spacing))
        step("tracking", ("input", "mask", "grouping", "motion"), None if previous is None else previous.key,
             lambda: self._tracking(p, outs, previous))
        step("wire", ("tracking", "mask"), spacing, lambda: self._wire(p, outs, spacing))
        step("walls", ("wire", "mask"), spacing, lambda: self._walls(p, outs, spacing))
        step("tip", ("wire", "mask"), None, lambda: self._tip(p, outs))
        step("risk", ("walls",), None, lambda: self._risk(p, outs))

        result = self._result(p, image, spacing, frame_index, outs, timings, cached, previous, keys["input"])
        object.__setattr__(result, "total_ms", (clock() - t_start) * 1000.0)
        return result

    # -- stages 1-6 ---------------------------------------------------------------------------

    @staticmethod
    def _slicing(p: Params, image: np.ndarray) -> _Out:
        if not p.enabled("slicing"):
            return _Out(image, OFF)
        s = p["slicing"]
        if _identity_slicing(s):
            return _Out(image)
        return _Out(gray_slice(image, offset=s["offset"], boost_range=s["boost_range"],
                               boost=s["boost"], equalize=s["equalize"]))

    @staticmethod
    def _window(p: Params, previous: tracking.Track | None, seed_arg, shape) -> tuple[int, int, int, int] | None:
        """The search window for stages 2-5 (:mod:`.search_window`): the union of the latest
        frames' fills (``previous.vessel_boxes``) grown by ``mask.window_px``, when that is on,
        the mask stage has a seed that is not automatic and lies in the window, and the window
        is not the whole frame; else None."""
        s = p["mask"]
        seed = seed_arg if seed_arg is not None else s["seed"]
        if (s["window_px"] <= 0 or not p.enabled("mask") or seed is None or previous is None
                or not previous.vessel_boxes):
            return None
        window = search_window.window_box(search_window.union(previous.vessel_boxes), s["window_px"], shape)
        return window if window is not None and search_window.contains_point(window, seed) else None

    @staticmethod
    def _in_window(image: np.ndarray, window, fn: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """``fn`` of ``image``, or with a ``window`` ``fn`` of that part of it, 0 elsewhere."""
        if window is None:
            return fn(image)
        x0, y0, x1, y1 = window
        out = np.zeros(image.shape, np.uint8)
        out[y0:y1, x0:x1] = fn(image[y0:y1, x0:x1])
        return out

    @staticmethod
    def _filter(p: Params, image: np.ndarray, window=None) -> _Out:
        if not p.enabled("filter"):
            return _Out((image, None), OFF)
        s = p["filter"]
        out = Chain._in_window(image, window, lambda part: fft_gaussian_lowpass(
            part, sigma_x=s["sigma_x"], sigma_y=s["sigma_y"], gain=s["gain"]))
        response = filter_spectrum(image.shape, sigma_x=s["sigma_x"], sigma_y=s["sigma_y"], gain=s["gain"])
        return _Out((out, response))

    @staticmethod
    def _edges(p: Params, image: np.ndarray, window=None) -> _Out:
        if not p.enabled("edges"):
            return _Out(image, OFF)
        s = p["edges"]
        return _Out(Chain._in_window(image, window, lambda part: canny_edges(
            part, low_threshold=s["low_threshold"], high_threshold=s["high_threshold"], aperture=s["aperture"],
            l2_gradient=s["l2_gradient"])))

    @staticmethod
    def _morphology(p: Params, image: np.ndarray, window=None) -> _Out:
        if not p.enabled("morphology"):
            return _Out(image, OFF)
        return _Out(Chain._in_window(image, window, lambda part: apply_morphology(part, p["morphology"]["ops"])))

    @staticmethod
    def _window_reach(p: Params) -> int:
        """How far inside the search window's sides a fill must stay to be trusted (px)."""
        f, m = p["filter"], p["mask"]
        reach = search_window.front_reach_px(
            sigma_px=max(f["sigma_x"], f["sigma_y"]) if p.enabled("filter") else None,
            aperture=p["edges"]["aperture"] if p.enabled("edges") else None,
            ops=p["morphology"]["ops"] if p.enabled("morphology") else ())
        return reach + m["close_px"] + m["grow_px"] + m["bright_grow_px"]

    @staticmethod
    def _mask(p: Params, outs: dict[str, _Out], seed_arg, window=None) -> _Out:
        s = p["mask"]
        target = {"input": outs["input"].value, "sliced": outs["slicing"].value,
                  "filtered": outs["filter"].value[0]}[s["apply_to"]]
        if not p.enabled("mask"):
            return _Out(_MaskOut(target, None, None, None, None), OFF)
        seed, source = seed_arg, "argument"
        if seed is None and s["seed"] is not None:
            seed, source = s["seed"], "preset"
        filtered, contour, front = outs["filter"].value[0], outs["morphology"].value, None
        mask = box = None
        if window is not None:
            try:
                mask = Chain._fill(p, contour, seed, window)
                box = markers.mask_bbox(mask)
            except ValueError:
                mask = None
            if mask is None or not search_window.holds(box, window, mask.shape, Chain._window_reach(p)):
                mask = box = window = None
                filter_out = Chain._filter(p, outs["slicing"].value)
                edges_out = Chain._edges(p, filter_out.value[0])
                front = (filter_out, edges_out, Chain._morphology(p, edges_out.value))
                filtered, contour = filter_out.value[0], front[2].value
                if s["apply_to"] == "filtered":
                    target = filtered
        try:
            if seed is None:
                seed, source = auto_seed(filtered, contour if p.enabled("edges") else None,
                                         threshold=s["auto_threshold"]), "auto"
            if mask is None:
                mask = Chain._fill(p, contour, seed, None)
                box = markers.mask_bbox(mask)
            lumen = grow_into_bright(mask, filtered, steps=s["bright_grow_px"], level=s["bright_level"])
        except ValueError as error:
            return _Out(_MaskOut(target, None, seed, source if seed is not None else None, None, None, window, front),
                        str(error))
        masked = apply_mask(target, mask, outside=s["outside"])
        return _Out(_MaskOut(masked, mask, seed, source, box, lumen, window, front))

    @staticmethod
    def _fill(p: Params, contour: np.ndarray, seed, window) -> np.ndarray:
        """The flood fill of ``contour`` from ``seed``, with a ``window`` only in it (a
        frame-sized mask either way); raises ValueError (:class:`MaskError`) as the fill does."""
        s = p["mask"]
        x0, y0, x1, y1 = (0, 0, contour.shape[1], contour.shape[0]) if window is None else window
        part = flood_fill_mask(contour[y0:y1, x0:x1], (float(seed[0]) - x0, float(seed[1]) - y0),
                               edge_map=p.enabled("edges"), tolerance=s["tolerance"],
                               connectivity=s["connectivity"], close_px=s["close_px"], holes=s["fill_holes"],
                               min_area_px=s["min_area_px"], max_area_fraction=s["max_area_fraction"],
                               grow_px=s["grow_px"], close_max_area_px=s["close_max_area_px"],
                               frame_area_px=contour.size)
        if window is None:
            return part
        mask = np.zeros(contour.shape, bool)
        mask[y0:y1, x0:x1] = part
        return mask

    @staticmethod
    def _second_pass(p: Params, m: _MaskOut) -> _Out:
        if not p.enabled("second_pass"):
            return _Out(m.masked, OFF)
        s = p["second_pass"]
        out = m.masked if _identity_slicing(s) else gray_slice(
            m.masked, offset=s["offset"], boost_range=s["boost_range"], boost=s["boost"], equalize=s["equalize"],
            mask=None if m.mask is None else m.mask.view(np.uint8))
        if s["filter"] and m.bbox is not None:
            out = lowpass_in_box(out, m.bbox, sigma_x=s["sigma_x"], sigma_y=s["sigma_y"], gain=s["gain"])
        elif s["filter"]:
            out = fft_gaussian_lowpass(out, sigma_x=s["sigma_x"], sigma_y=s["sigma_y"], gain=s["gain"])
        return _Out(out)

    # -- stages 7-12 (functions of the detection modules) ------------------------------------

    def _template_state(self, p: Params) -> tuple:
        """Identity of the template images on disk (path, size, modification time)."""
        state = []
        for ref in p["templates"]["templates"]:
            try:
                st = os.stat(ref.path)
                state.append((ref.path, st.st_size, st.st_mtime_ns))
            except OSError:
                state.append((ref.path, None, None))
        return tuple(state)

    def _template_images(self, p: Params, states: tuple) -> tuple[list[np.ndarray], list[str]]:
        images, problems = [], []
        for index, state in enumerate(states):
            ref = p["templates"]["templates"][index]
            if state not in self._templates:
                try:
                    self._templates[state] = markers.load_template(ref.path)
                except UtmrError as error:
                    self._templates[state] = str(error)
            loaded = self._templates[state]
            if isinstance(loaded, str):
                problems.append(f"template {index}: {loaded}")
            else:
                images.append(loaded)
        return images, problems

    @staticmethod
    def _keep_inside(c: markers.Candidates, mask: np.ndarray | None) -> markers.Candidates:
        if mask is None or len(c) == 0:
            return c
        rows, cols = mask.shape
        ix = np.clip(np.floor(c.xy[:, 0] + 0.5).astype(np.intp), 0, cols - 1)
        iy = np.clip(np.floor(c.xy[:, 1] + 0.5).astype(np.intp), 0, rows - 1)
        keep = mask[iy, ix]
        return markers.Candidates(c.xy[keep], c.score[keep], c.source[keep], c.size_px[keep])

    @staticmethod
    def _not_searched(p: Params, stage: str, m: _MaskOut) -> _Out | None:
        """No candidates from the candidate stage ``stage``, and why, when it cannot search:
        it is switched off, or the mask stage is on but gave no mask; else None."""
        if not p.enabled(stage):
            return _Out(markers.Candidates.empty(), OFF)
        if p.enabled("mask") and m.mask is None:
            return _Out(markers.Candidates.empty(), _needs("mask", "the vessel mask"))
        return None

    def _match(self, p: Params, image: np.ndarray, m: _MaskOut, states: tuple | None) -> _Out:
        not_searched = self._not_searched(p, "templates", m)
        if not_searched is not None:
            return not_searched
        if not p["templates"]["templates"]:
            return _Out(markers.Candidates.empty(), "no templates in the parameters")
        images, problems = self._template_images(p, states)
        if not images:
            return _Out(markers.Candidates.empty(), "; ".join(problems))
        roi = None
        if m.bbox is not None:
            margin = p["templates"]["roi_margin_px"]
            x0, y0, x1, y1 = m.bbox
            roi = (max(0, x0 - margin), max(0, y0 - margin), x1 + margin, y1 + margin)
        try:
            found = markers.match_templates(image, images, threshold=p["templates"]["threshold"], roi=roi)
        except ValueError as error:
            return _Out(markers.Candidates.empty(), str(error))
        return _Out(self._keep_inside(found, m.lumen), "; ".join(problems) or None)

    @staticmethod
    def _blobs(p: Params, image: np.ndarray, m: _MaskOut) -> _Out:
        not_searched = Chain._not_searched(p, "blobs", m)
        if not_searched is not None:
            return not_searched
        s = p["blobs"]
        lo, hi = s["threshold_range"]
        try:
            found = markers.detect_blobs(
                image, min_threshold=lo, max_threshold=hi, threshold_step=s["threshold_step"],
                min_area=s["area_range"][0], max_area=s["area_range"][1],
                min_circularity=s["min_circularity"], max_circularity=s["max_circularity"],
                min_convexity=s["min_convexity"], max_convexity=s["max_convexity"],
                min_inertia=s["min_inertia"], max_inertia=s["max_inertia"], roi=m.bbox, mask=m.mask,
                min_repeatability=s["min_repeatability"])
        except ValueError as error:
            return _Out(markers.Candidates.empty(), str(error))
        keep = found.score >= s["min_score"]
        return _Out(markers.Candidates(found.xy[keep], found.score[keep], found.source[keep], found.size_px[keep]))

    @staticmethod
    def _dog(p: Params, image: np.ndarray, m: _MaskOut) -> _Out:
        not_searched = Chain._not_searched(p, "dog", m)
        if not_searched is not None:
            return not_searched
        s = p["dog"]
        try:
            found = dog.detect_dog(image, sigma_small_px=s["sigma_small_px"], sigma_large_px=s["sigma_large_px"],
                                   threshold=s["threshold"], min_separation_px=s["min_separation_px"],
                                   max_elongation=s["max_elongation"], peak_map=s["peak_map"],
                                   min_snr=s["min_snr"], curvature_sigma_px=s["curvature_sigma_px"],
                                   min_curvature_snr=s["min_curvature_snr"], max_depth=s["max_depth"],
                                   search_margin_px=s["search_margin_px"],
                                   refine=s["refine"], lumen_grow_px=s["lumen_grow_px"],
                                   lumen_grow_level=s["lumen_grow_level"],
                                   roi=None if m.mask is None else markers.grown_box(
                                       m.bbox, s["search_margin_px"] + s["lumen_grow_px"], m.mask.shape),
                                   mask=m.mask)
        except ValueError as error:
            return _Out(markers.Candidates.empty(), str(error))
        return _Out(found)

    @staticmethod
    def _motion(p: Params, image: np.ndarray, m: _MaskOut, previous: tracking.Track | None) -> _Out:
        not_searched = Chain._not_searched(p, "motion", m)
        if not_searched is not None:
            return _Out(motion.Motion(not_searched.value), not_searched.reason)
        s = p["motion"]
        recent = () if previous is None else previous.recent[-s["frames"]:]
        if len(recent) < s["min_frames"]:
            return _Out(motion.Motion(markers.Candidates.empty()),
                        f"{len(recent)} of {s['min_frames']} previous frames")
        roi = None if m.mask is None else markers.grown_box(m.bbox, s["search_margin_px"], m.mask.shape)
        try:
            found = motion.detect_motion(image, recent, threshold=s["threshold"], sigma_px=s["sigma_px"],
                                         min_separation_px=s["min_separation_px"],
                                         search_margin_px=s["search_margin_px"], roi=roi, mask=m.mask)
        except ValueError as error:
            return _Out(motion.Motion(markers.Candidates.empty()), str(error))
        return _Out(found)

    @staticmethod
    def _grouping(p: Params, outs: dict[str, _Out], spacing: tuple[float, float]) -> _Out:
        moved: motion.Motion = outs["motion"].value
        cands = markers.Candidates.concat(outs["templates"].value, outs["blobs"].value, outs["dog"].value,
                                          moved.candidates)
        if not p.enabled("grouping"):
            return _Out(grouping.Markers(cands.xy, cands.score, np.ones(len(cands), int), cands.size_px), OFF)
        s = p["grouping"]
        distance_px = grouping.distance_mm_to_px(s["distance"], spacing) if s["unit"] == "mm" else s["distance"]
        found = grouping.group_candidates(cands, distance_px=distance_px)
        m = outs["mask"].value
        if s["refine"] == "detrended_centroid" and len(found.xy) and m.lumen is not None:
            placed = subpixel.detrended_centroid(outs["input"].value, found.xy, lumen=m.lumen,
                                                 radius_px=s["refine_radius_px"],
                                                 ring_width_px=s["refine_ring_width_px"])
            keep = ~(placed.roundness < s["refine_min_roundness"])  # NaN: not placed, kept
            found = grouping.merge_close(found.subset(keep).moved_to(placed.xy[keep]), distance_px=distance_px)
            if not len(found.xy):
                return _Out(found, "no marker passed the round-void test")
        found = found.subset(~Chain._staying_put(p, moved, found.xy))
        return _Out(found, None if len(found.xy) else "no marker candidates")

    @staticmethod
    def _staying_put(p: Params, moved: motion.Motion, xy: np.ndarray) -> np.ndarray:
        """Which markers at ``xy`` did not darken against the motion stage's background while
        most did (``motion.static_below``; none when it is 0 or the stage gave no map)."""
        below = p["motion"]["static_below"]
        if below <= 0 or moved.darkening is None or not len(xy):
            return np.zeros(len(xy), bool)
        return motion.static_markers(moved.at(xy), below=below, moved=p["motion"]["threshold"])

    @staticmethod
    def _tracking(p: Params, outs: dict[str, _Out], previous: tracking.Track | None) -> _Out:
        found = outs["grouping"].value
        if not p.enabled("tracking"):
            none = np.zeros(len(found), int)
            return _Out(tracking.Tracked(found, none + 1, none, 0, np.zeros((0, 2)), np.zeros((0, 2))), OFF)
        s, g = p["tracking"], p["grouping"]
        tracked = tracking.track_markers(
            outs["input"].value, found, previous, lumen=outs["mask"].value.lumen, match_px=s["match_px"],
            gate_px=s["gate_px"], min_peak=s["min_peak"], min_mean=s["min_mean"], min_depth=s["min_depth"],
            min_age=s["min_age"], max_coast=s["max_coast"],
            min_roundness=g["refine_min_roundness"], radius_px=g["refine_radius_px"],
            ring_width_px=g["refine_ring_width_px"], still_px=s["still_px"], moved_px=s["moved_px"],
            static_reach_px=s["static_reach_px"], static_confirm=s["static_confirm"])
        # a recovered marker where the motion stage sees a spot staying put is not put back
        put_back = Chain._staying_put(p, outs["motion"].value, tracked.markers.xy) & (tracked.coast > 0)
        if put_back.any():
            keep = ~put_back
            tracked = replace(tracked, markers=tracked.markers.subset(keep), age=tracked.age[keep],
                              coast=tracked.coast[keep])
        if outs["mask"].value.lumen is None:
            return _Out(tracked, "no vessel mask: nothing to track in")
        if previous is None:
            return _Out(tracked, "no previous frame")
        empty = tracked.dropped and not len(tracked.markers)
        return _Out(tracked, "every marker lay on a static void" if empty else None)

    @staticmethod
    def _wire(p: Params, outs: dict[str, _Out], spacing: tuple[float, float]) -> _Out:
        found = outs["tracking"].value.markers
        everything = np.arange(len(found.xy))
        if not p.enabled("wire"):
            return _Out(_WireOut(None, everything), OFF)
        s = p["wire"]
        selected = everything
        if s["border_margin_px"] > 0:
            rows, cols = outs["input"].value.shape
            x, y, margin = found.xy[:, 0], found.xy[:, 1], s["border_margin_px"]
            selected = everything[(x >= margin - 0.5) & (x <= cols - 0.5 - margin)
                                  & (y >= margin - 0.5) & (y <= rows - 0.5 - margin)]
        if s["max_gap_mm"] > 0 and len(selected) > 1:
            selected = selected[main_chain(found.xy[selected], found.score[selected],
                                           max_gap_px=grouping.distance_mm_to_px(s["max_gap_mm"], spacing))]
        size = None if found.size_px is None else found.size_px[selected]
        try:
            fitted = wire.fit_wire(found.xy[selected], mask=outs["mask"].value.lumen,
                                   marker_score=found.score[selected], marker_size=size,
                                   samples_per_gap=s["samples_per_gap"], degree=s["degree"],
                                   straightest_ends=s["ends"] == "straightest")
        except ValueError as error:
            return _Out(_WireOut(None, selected), str(error))
        on_path = selected[fitted.order]
        if s["off_path"] == "drop":
            return _Out(_WireOut(fitted, on_path))
        off_path = np.ones(len(found.xy), bool)
        off_path[on_path] = False
        return _Out(_WireOut(fitted, np.concatenate([on_path, selected[off_path[selected]]])))

    @staticmethod
    def _walls(p: Params, outs: dict[str, _Out], spacing: tuple[float, float]) -> _Out:
        if not p.enabled("walls"):
            return _Out(None, OFF)
        mask, fitted = outs["mask"].value.lumen, outs["wire"].value.fitted
        if mask is None:
            return _Out(None, _needs("mask", "the vessel mask"))
        if fitted is None:
            return _Out(None, _needs("wire", "the wire"))
        s = p["walls"]
        if s["method"] == "exact":
            found = walls.exact_wall_distance(mask, fitted.spline_xy, spacing_mm=spacing)
        else:
            found = walls.sparse_ray_distance(mask, fitted.spline_xy, spacing_mm=spacing, n_angles=s["n_angles"],
                                              max_radius_px=s["max_radius_px"], step_px=s["step_px"])
        index = found.min_index()
        return _Out(_WallsOut(found, index), None if index is not None else "no wall within reach of the wire")

    @staticmethod
    def _tip(p: Params, outs: dict[str, _Out]) -> _Out:
        if not p.enabled("tip"):
            return _Out(None, OFF)
        mask, fitted = outs["mask"].value.lumen, outs["wire"].value.fitted
        if mask is None:
            return _Out(None, _needs("mask", "the vessel mask"))
        if fitted is None:
            return _Out(None, _needs("wire", "the wire"))
        s = p["tip"]
        try:
            return _Out(tip_angle.tip_angle(mask, fitted.spline_xy, fitted.tip_xy,
                                            box_width_px=s["box_width_px"], box_height_px=s["box_height_px"]))
        except ValueError as error:
            return _Out(None, str(error))

    @staticmethod
    def _risk(p: Params, outs: dict[str, _Out]) -> _Out:
        if not p.enabled("risk"):
            return _Out(None, OFF)
        found = outs["walls"].value
        if found is None:
            return _Out(None, _needs("walls", "wall distances"))
        s = p["risk"]
        try:
            return _Out(risk.risk_colors(found.walls.distance_mm, safe_mm=s["safe_mm"], medium_mm=s["medium_mm"],
                                         danger_mm=s["danger_mm"]))
        except ValueError as error:
            return _Out(None, str(error))

    # -- result -------------------------------------------------------------------------------

    @staticmethod
    def _result(p: Params, image: np.ndarray, spacing, frame_index, outs: dict[str, _Out],
                timings: dict[str, float], cached: set[str], previous: tracking.Track | None,
                image_key) -> FrameResult:
        m: _MaskOut = outs["mask"].value
        front = (outs["filter"], outs["edges"], outs["morphology"]) if m.front is None else m.front
        filtered, response = front[0].value
        fitted: wire.Wire | None = outs["wire"].value.fitted
        selected: np.ndarray = outs["wire"].value.selected
        wall_out: _WallsOut | None = outs["walls"].value
        tracked: tracking.Tracked = outs["tracking"].value
        found = tracked.markers
        angle = outs["tip"].value
        colors = outs["risk"].value
        # FrameResult keeps the DoG and motion candidates with the blobs' (source tells them apart)
        template_c = outs["templates"].value
        blob_c = markers.Candidates.concat(outs["blobs"].value, outs["dog"].value, outs["motion"].value.candidates)

        def overlay() -> np.ndarray:
            if fitted is None:
                return risk.draw_overlay(image, spline_xy=np.zeros((0, 2)), segment_rgb=np.zeros((0, 3)),
                                         markers_xy=found.xy)
            segment = colors if colors is not None else np.tile(
                np.array(UNKNOWN_RGB, np.uint8), (max(len(fitted.spline_xy) - 1, 0), 1))
            min_point = min_wall = min_label = None
            if wall_out is not None and wall_out.min_index is not None:
                min_point = fitted.spline_xy[wall_out.min_index]
                min_wall = wall_out.walls.wall_xy[wall_out.min_index]
                min_label = f"{wall_out.walls.distance_mm[wall_out.min_index]:.1f} mm"
            return risk.draw_overlay(
                image, spline_xy=fitted.spline_xy, segment_rgb=segment, markers_xy=fitted.markers_xy,
                tip_xy=fitted.tip_xy, tip_box=None if angle is None else angle.box, min_point=min_point,
                min_wall_xy=min_wall, min_label=min_label,
                angle_label=None if angle is None else f"{angle.angle_deg:.0f} deg")

        images = LazyImages({
            "input": lambda: image,
            "sliced": lambda: outs["slicing"].value,
            "spectrum": lambda: spectrum_image(filtered),
            "filtered": lambda: filtered,
            "edges": lambda: front[1].value,
            "morphology": lambda: front[2].value,
            "mask": lambda: None if m.lumen is None else m.lumen.view(np.uint8) * np.uint8(255),
            "masked": lambda: m.masked,
            "second_pass": lambda: outs["second_pass"].value,
            "candidates": lambda: draw_candidates(image, markers.Candidates.concat(template_c, blob_c)),
            "markers": lambda: draw_markers(image, found.xy, None if fitted is None else fitted.tip_xy,
                                            recovered=tracked.coast > 0),
            "overlay": overlay,
        })
        reasons = {name: outs[name].reason for name in STAGE_NAMES if outs[name].reason}
        on_wire = np.zeros(len(found), bool)
        on_wire[selected] = True
        return FrameResult(
            frame_index=frame_index, params=p, spacing_mm=spacing, images=images,
            seed_xy=m.seed_xy, seed_source=m.seed_source, mask=m.lumen, bbox=m.bbox, window=m.window,
            template_candidates=template_c, blob_candidates=blob_c, markers=found, wire_markers=selected,
            wire=fitted,
            walls=None if wall_out is None else wall_out.walls,
            min_index=None if wall_out is None else wall_out.min_index,
            tip_angle=angle, risk_rgb=colors, filter_response=response,
            timings_ms=timings, reasons=reasons, cached=frozenset(cached), recovered=tracked.coast > 0,
            track=Chain._track(p, image, frame_index, found.subset(on_wire), tracked.age[on_wire],
                               tracked.coast[on_wire], tracked.still_xy, previous, image_key, m.bbox),
        )

    @staticmethod
    def _track(p: Params, image: np.ndarray, frame_index, found: grouping.Markers, age: np.ndarray,
               coast: np.ndarray, still_xy: np.ndarray, previous: tracking.Track | None,
               image_key, vessel_box) -> tracking.Track:
        """What the next frame takes as ``previous``: with the previous frames' fill boxes and
        this one's (``vessel_box``, None without a fill); with the motion stage on, the latest
        ``motion.frames`` input frames up to this one (``image_key``, the frame's checksum when
        the chain caches, is its identity)."""
        boxes = tracking.latest_boxes(() if previous is None else previous.vessel_boxes, vessel_box)
        if not p.enabled("motion"):
            return tracking.Track(frame_index, found, age, coast, still_xy, vessel_boxes=boxes)
        recent, ids = ((), ()) if previous is None else (previous.recent, previous.recent_ids)
        track = tracking.Track(frame_index, found, age, coast, still_xy, recent, ids, boxes)
        return track.with_frame(image, p["motion"]["frames"], image_key)


def main_chain(xy: np.ndarray, score: np.ndarray, *, max_gap_px: float) -> np.ndarray:
    """Indices of the markers in the largest group linked by gaps of at most ``max_gap_px``
    (px; single linkage), in index order. Ties go to the group with the higher total score,
    then to the one holding the lowest index."""
    points = np.asarray(xy, np.float64).reshape(-1, 2)
    if len(points) == 0:
        return np.zeros(0, int)
    gaps = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    a, b = np.nonzero(np.triu(gaps <= max_gap_px, 1))
    labels, k = grouping.linked_groups(len(points), a.tolist(), b.tolist())
    labels = np.array(labels)
    counts = np.bincount(labels, minlength=k)
    totals = np.bincount(labels, weights=np.asarray(score, np.float64), minlength=k)
    # groups are numbered by their lowest index, so on equal counts and totals the lower number wins
    best = max(range(k), key=lambda g: (counts[g], totals[g], -g))
    return np.flatnonzero(labels == best)


def detect_scan(scan, params: Params, *, seed_xy=None, progress: Callable[[int, int], None] | None = None,
                cancel: Callable[[], bool] | None = None):
    """Run the chain over every frame of ``scan`` (a :class:`utmr.scan.Scan`; frames as
    ``scan.display(i)`` with the series window) and return a detections
    :class:`~utmr.points.PointsFile`. Per frame: the markers as ``points`` and
    :meth:`FrameResult.to_frame_entry`'s other keys. ``progress(done, total)`` is called after
    each frame; ``cancel()`` returning true stops with :class:`Cancelled`."""
    from utmr.points import FramePoints, PointsFile

    chain = Chain(params, cache=False)
    total = scan.n_frames
    frames = []
    result = None
    for index in range(total):
        if cancel is not None and cancel():
            raise Cancelled(f"cancelled after {index} of {total} frames")
        result = chain.run(scan.display(index), spacing_mm=scan.pixel_spacing_mm, seed_xy=seed_xy,
                           frame_index=index, previous=None if result is None else result.track)
        entry = result.to_frame_entry()
        points = entry.pop("points")
        frames.append(FramePoints(frame=index, source=scan.sources[index], points=np.asarray(points).reshape(-1, 2),
                                  extra=entry))
        if progress is not None:
            progress(index + 1, total)
    extra = {"generator": "utmr detect", "params": params.to_document()}
    return PointsFile(kind="detections", scan=scan.name, image_size=tuple(scan.image_size),
                      pixel_spacing_mm=tuple(scan.pixel_spacing_mm), frames=frames, extra=extra)
