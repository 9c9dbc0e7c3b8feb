"""The one declaration of every parameter of the processing chain.

Each :class:`Stage` of :data:`SCHEMA` (in chain order) lists its :class:`Param` records. The
preset format (:mod:`utmr.pipeline.params`), the workbench's parameter panel, the command-line
override ``--set stage.name=value`` and any parameter search are all generated from this table;
no other module declares a parameter, its default or its range.

Parameter kinds and their values (as held by :class:`~utmr.pipeline.params.Params`):

``float``, ``int``, ``bool``
    a number (within ``minimum`` .. ``maximum``) or a flag.
``choice``
    one of ``choices`` (strings or ints).
``range``
    a ``(lo, hi)`` pair with ``minimum <= lo <= hi <= maximum``; ints when ``integer``.
``point``
    ``None`` (automatic) or an ``(x, y)`` pixel position, x = column, y = row.
``morph_ops``
    a tuple of :class:`MorphOp` (at most ``maximum`` of them), applied in order.
``templates``
    a tuple of :class:`TemplateRef` (at most ``maximum`` of them).

Every stage has, besides its parameters, an ``enabled`` flag when ``can_disable``; a switched-off
stage passes its input through.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

KINDS = ("float", "int", "bool", "choice", "range", "point", "morph_ops", "templates")
MORPH_OPERATIONS = ("dilate", "erode", "open", "close", "gradient", "tophat", "blackhat")
MORPH_SHAPES = ("rect", "cross", "ellipse")
MORPH_SIZE_LIMITS = (1, 51)
TEMPLATE_SIZE_LIMITS = (3, 101)
TUNABLE_KINDS = ("float", "int", "bool", "choice", "range")


@dataclass(frozen=True)
class MorphOp:
    """One morphology operation: ``op`` of :data:`MORPH_OPERATIONS`, a ``size`` x ``size`` px
    structuring element of ``shape`` (:data:`MORPH_SHAPES`)."""

    op: str
    size: int
    shape: str = "ellipse"


@dataclass(frozen=True)
class TemplateRef:
    """A marker template image: ``path`` (absolute in memory; relative to the preset file on
    disk), the ``center`` [x, y] px of the frame it was cut from (``None`` if unknown) and its
    ``size`` in px (square)."""

    path: str
    center: tuple[float, float] | None
    size: int


@dataclass(frozen=True)
class Param:
    """One parameter: where it lives (``stage``, ``name``), its ``kind`` (:data:`KINDS`), its
    ``default``, limits ``minimum`` / ``maximum`` (for ``morph_ops`` / ``templates`` the
    maximum is the longest list), slider ``step``, ``unit`` and a one-line ``help``.
    ``required=False`` marks a parameter added after presets were first written: a preset
    without it loads with the default (every other parameter must be in a preset).
    ``tunable=False`` keeps it out of :func:`search_space`."""

    stage: str
    name: str
    kind: str
    default: Any
    minimum: float | None = None
    maximum: float | None = None
    step: float | None = None
    unit: str = ""
    help: str = ""
    choices: tuple | None = None
    integer: bool = False
    required: bool = True
    tunable: bool = True

    @property
    def path(self) -> str:
        """``"stage.name"``, as used by ``--set`` and :meth:`Params.get`."""
        return f"{self.stage}.{self.name}"

    def validate(self, value: Any) -> Any:
        """Return ``value`` in its normalised form (tuples, floats) or raise ``ValueError``
        with a message such as ``"400 is above the maximum 255"``."""
        return _VALIDATORS[self.kind](self, value)

    def to_json(self, value: Any, relative_to=None) -> Any:
        """The JSON form of a normalised ``value`` (lists instead of tuples). Template paths are
        written relative to the folder ``relative_to`` when given."""
        if self.kind == "range":
            return [value[0], value[1]]
        if self.kind == "point":
            return None if value is None else [value[0], value[1]]
        if self.kind == "morph_ops":
            return [{"op": m.op, "size": m.size, "shape": m.shape} for m in value]
        if self.kind == "templates":
            return [_template_json(t, relative_to) for t in value]
        return value


@dataclass(frozen=True)
class Stage:
    """One stage of the chain: its ``name`` (the key in presets and ``--set`` paths), a
    ``label`` for people, a ``help`` line and its ``params``. ``ordered`` lists groups of
    parameters whose values must not decrease in the order given (``strict_order``: must
    increase, e.g. ``danger_mm < medium_mm < safe_mm``).
    ``default_enabled`` is whether the stage is on in :meth:`Params.defaults`. ``required=False``
    marks a stage added after presets were first written: a preset without it loads with the
    stage at its defaults."""

    name: str
    label: str
    help: str
    params: tuple[Param, ...]
    can_disable: bool = True
    default_enabled: bool = True
    required: bool = True
    ordered: tuple[tuple[str, ...], ...] = ()
    strict_order: bool = False

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(f"stage {self.name!r} has no parameter {name!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)


def _template_json(ref: TemplateRef, relative_to) -> dict:
    path = ref.path
    if relative_to is not None:
        path = os.path.relpath(path, relative_to)
    path = path.replace(os.sep, "/")
    center = None if ref.center is None else [ref.center[0], ref.center[1]]
    return {"path": path, "center": center, "size": ref.size}


def _fmt(value: Any) -> str:
    """A value as people read it in a message: ``400`` for 400.0, quotes around strings."""
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value) if isinstance(value, str) else str(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)) and math.isfinite(value)


def _check_limits(p: Param, value: float) -> None:
    if p.minimum is not None and value < p.minimum:
        raise ValueError(f"{_fmt(value)} is below the minimum {_fmt(p.minimum)}")
    if p.maximum is not None and value > p.maximum:
        raise ValueError(f"{_fmt(value)} is above the maximum {_fmt(p.maximum)}")


def _v_float(p: Param, value: Any) -> float:
    if not _is_number(value):
        raise ValueError(f"{value!r} is not a finite number")
    _check_limits(p, value)
    return float(value)


def _v_int(p: Param, value: Any) -> int:
    if not _is_int(value):
        raise ValueError(f"{value!r} is not an integer")
    _check_limits(p, value)
    return int(value)


def _v_bool(p: Param, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{value!r} is not true or false")
    return value


def _v_choice(p: Param, value: Any) -> Any:
    for choice in p.choices or ():
        if type(choice) is type(value) and choice == value:
            return choice
    allowed = ", ".join(_fmt(c) for c in p.choices or ())
    raise ValueError(f"{value!r} is not one of {allowed}")


def _v_range(p: Param, value: Any) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"{value!r} is not a [low, high] pair")
    check = _is_int if p.integer else _is_number
    for v in value:
        if not check(v):
            raise ValueError(f"{v!r} is not {'an integer' if p.integer else 'a finite number'}")
        _check_limits(p, v)
    lo, hi = value
    if lo > hi:
        raise ValueError(f"low {_fmt(lo)} is above high {_fmt(hi)}")
    return (int(lo), int(hi)) if p.integer else (float(lo), float(hi))


def _v_xy(value: Any, what: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2 or not all(_is_number(v) for v in value):
        raise ValueError(f"{what} {value!r} is not an [x, y] pair of numbers")
    return (float(value[0]), float(value[1]))


def _v_point(p: Param, value: Any) -> tuple[float, float] | None:
    if value is None:
        return None
    x, y = _v_xy(value, "point")
    if x < 0 or y < 0:
        raise ValueError(f"point [{_fmt(x)}, {_fmt(y)}] has a negative coordinate")
    return (x, y)


def _check_keys(item: Any, index: int, required: tuple[str, ...]) -> None:
    if not isinstance(item, dict):
        raise ValueError(f"[{index}]: {item!r} is not an object")
    unknown = sorted(set(item) - set(required))
    if unknown:
        raise ValueError(f"[{index}]: unknown key {unknown[0]!r} (known: {', '.join(required)})")
    missing = [k for k in required if k not in item]
    if missing:
        raise ValueError(f"[{index}]: missing key {missing[0]!r}")


def _as_list(p: Param, value: Any) -> list:
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{value!r} is not a list")
    if p.maximum is not None and len(value) > p.maximum:
        raise ValueError(f"{len(value)} entries; at most {int(p.maximum)} are allowed")
    return list(value)


def _v_morph_ops(p: Param, value: Any) -> tuple[MorphOp, ...]:
    out = []
    for i, item in enumerate(_as_list(p, value)):
        if isinstance(item, MorphOp):
            item = {"op": item.op, "size": item.size, "shape": item.shape}
        _check_keys(item, i, ("op", "size", "shape"))
        if item["op"] not in MORPH_OPERATIONS:
            raise ValueError(f"[{i}].op: {item['op']!r} is not one of {', '.join(MORPH_OPERATIONS)}")
        if item["shape"] not in MORPH_SHAPES:
            raise ValueError(f"[{i}].shape: {item['shape']!r} is not one of {', '.join(MORPH_SHAPES)}")
        size = item["size"]
        lo, hi = MORPH_SIZE_LIMITS
        if not _is_int(size) or not lo <= size <= hi:
            raise ValueError(f"[{i}].size: {size!r} is not an integer in {lo}..{hi}")
        out.append(MorphOp(item["op"], int(size), item["shape"]))
    return tuple(out)


def _v_templates(p: Param, value: Any) -> tuple[TemplateRef, ...]:
    out = []
    for i, item in enumerate(_as_list(p, value)):
        if isinstance(item, TemplateRef):
            item = {"path": item.path, "center": item.center, "size": item.size}
        _check_keys(item, i, ("path", "center", "size"))
        if not isinstance(item["path"], str) or not item["path"]:
            raise ValueError(f"[{i}].path: {item['path']!r} is not a file name")
        center = None if item["center"] is None else _v_xy(item["center"], f"[{i}].center")
        size = item["size"]
        lo, hi = TEMPLATE_SIZE_LIMITS
        if not _is_int(size) or not lo <= size <= hi or size % 2 == 0:
            raise ValueError(f"[{i}].size: {size!r} is not an odd integer in {lo}..{hi}")
        out.append(TemplateRef(item["path"], center, int(size)))
    return tuple(out)


_VALIDATORS = {
    "float": _v_float,
    "int": _v_int,
    "bool": _v_bool,
    "choice": _v_choice,
    "range": _v_range,
    "point": _v_point,
    "morph_ops": _v_morph_ops,
    "templates": _v_templates,
}


def _stage(name, label, help, params, **kw) -> Stage:
    return Stage(name, label, help, tuple(Param(name, *a, **k) for a, k in params), **kw)


def _p(*args, **kwargs):
    """Shorthand for one :class:`Param` (without its stage) in :data:`SCHEMA` below."""
    return args, kwargs


def _slicing_params(prefix: str = "") -> list:
    return [
        _p("offset", "int", 0, -255, 255, 1, unit="gray levels",
          help="Brightness offset added to every gray level (saturating at 0 and 255)."),
        _p("boost_range", "range", (0, 255), 0, 255, 1, unit="gray levels", integer=True,
          help=f"Gray range of the {prefix}input that gets the boost (inclusive)."),
        _p("boost", "int", 0, -255, 255, 1, unit="gray levels",
          help="Added to the gray levels inside the boost range (saturating)."),
        _p("equalize", "bool", False,
          help="Histogram equalisation before offset and boost."),
    ]


def _filter_params() -> list:
    return [
        _p("sigma_x", "float", 1.0, 0.1, 20.0, 0.1, unit="px",
          help="Gaussian standard deviation along x (columns)."),
        _p("sigma_y", "float", 1.0, 0.1, 20.0, 0.1, unit="px",
          help="Gaussian standard deviation along y (rows)."),
        _p("gain", "float", 1.0, 0.1, 4.0, 0.05,
          help="Gain of the filter (its response at zero frequency); output saturates at 255."),
    ]


SCHEMA: tuple[Stage, ...] = (
    _stage("slicing", "Gray-level slicing",
           "Brightness offset and a boost of a chosen gray range, both saturating; optional "
           "histogram equalisation.",
           _slicing_params()),
    _stage("filter", "Gaussian low-pass (FFT)",
           "Gaussian low-pass filter applied in the frequency domain.",
           _filter_params()),
    _stage("edges", "Canny edges",
           "Canny edge detection; thresholds are in units of the 3 x 3 Sobel gradient and are "
           "scaled for larger apertures.",
           [
               _p("low_threshold", "float", 30.0, 0.0, 1000.0, 1.0, unit="gradient",
                 help="Hysteresis low threshold: weaker edges are dropped."),
               _p("high_threshold", "float", 90.0, 0.0, 1000.0, 1.0, unit="gradient",
                 help="Hysteresis high threshold: stronger edges start an edge chain."),
               _p("aperture", "choice", 3, choices=(3, 5, 7), unit="px",
                 help="Sobel aperture size."),
               _p("l2_gradient", "bool", False,
                 help="Use the exact L2 gradient magnitude instead of |dx| + |dy|."),
           ],
           ordered=(("low_threshold", "high_threshold"),)),
    _stage("morphology", "Morphology",
           "Ordered list of morphological operations that close the vessel contour.",
           [
               _p("ops", "morph_ops", (MorphOp("close", 3, "ellipse"),), maximum=8,
                 help="Operations applied in order: dilate, erode, open, close, gradient, "
                 "tophat, blackhat; each with a kernel size (px) and shape."),
           ]),
    _stage("mask", "Vessel mask (flood fill)",
           "Flood fill of the closed contour from a seed inside the lumen; gives the vessel "
           "mask and the masked image.",
           [
               _p("seed", "point", None, 0.0, None, 1.0, unit="px",
                 help="Seed [x, y] inside the lumen; empty = automatic (centre of the widest "
                 "bright region not crossed by an edge)."),
               _p("auto_threshold", "int", 0, 0, 255, 1, unit="gray levels",
                 help="Brightness threshold of the filtered image for the automatic seed; "
                 "0 = Otsu's threshold."),
               _p("tolerance", "int", 0, 0, 254, 1, unit="gray levels",
                 help="Flood-fill tolerance: neighbours within this many gray levels of the seed "
                 "are filled (0 for an edge image)."),
               _p("connectivity", "choice", 4, choices=(4, 8),
                 help="Pixel connectivity of the fill (4 cannot leak through a diagonal edge)."),
               _p("close_px", "int", 0, 0, 31, 1, unit="px",
                 help="Close the filled region with a disc of this size (takes in marker voids "
                 "that touch the wall); 0 = off."),
               _p("close_max_area_px", "int", 0, 0, 2000, 5, unit="px²", required=False,
                 help="Of what the closing adds keep only the parts of at most this area (marker "
                 "notches), not wide concavities such as the bifurcation's apex; 0 = keep all."),
               _p("grow_px", "int", 0, 0, 15, 1, unit="px", required=False,
                 help="Dilate the final mask by this many px (takes in voids touching the wall); "
                 "0 = off."),
               _p("bright_grow_px", "int", 0, 0, 10, 1, unit="px", required=False,
                 help="Then grow the vessel mask by up to this many px into bright neighbours "
                 "(the partial-volume rim along the wall the fill leaves out) for the wall "
                 "distances and the tip angle; candidates are still searched in the fill, and "
                 "the masked image keeps it; 0 = off."),
               _p("bright_level", "float", 0.5, 0.0, 1.0, 0.01, required=False,
                 help="Bright means at least this fraction of the lumen's median gray level "
                 "in the filtered image (its input when the filter is off)."),
               _p("window_px", "int", 0, 0, 160, 4, unit="px", required=False, tunable=False,
                 help="Search window: with the previous frames' fills known, the filter, edges, "
                 "morphology and fill run only in their bounding box grown by this many px (on the "
                 "whole frame again when the new fill comes within the stages' reach of the "
                 "window's edge: keep it above about 4 filter sigmas plus the morphology's kernels); "
                 "nearly the whole frame's result (rounding and Canny's far edge links differ), "
                 "faster; 0 = the whole frame every time. Not with an automatic seed."),
               _p("fill_holes", "bool", True,
                 help="Fill holes inside the mask (markers inside the lumen stay inside)."),
               _p("min_area_px", "int", 50, 1, 100000, 10, unit="px",
                 help="A smaller fill is reported, not returned as a mask."),
               _p("max_area_fraction", "float", 0.5, 0.01, 1.0, 0.01,
                 help="A fill covering more of the frame than this is reported as flooding."),
               _p("apply_to", "choice", "sliced", choices=("input", "sliced", "filtered"),
                 help="Image the mask is applied to for the masked image."),
               _p("outside", "choice", "zero", choices=("zero", "mean", "edge"),
                 help="Value outside the mask in the masked image: 0, the mean inside, or the "
                 "median along the mask's edge."),
           ]),
    _stage("second_pass", "Second pass",
           "Gray-level slicing and low-pass filtering again, on the masked image.",
           _slicing_params("masked ") + [
               _p("filter", "bool", False, help="Apply the Gaussian low-pass in this pass."),
           ] + _filter_params(),
           default_enabled=False),
    _stage("templates", "Template matching",
           "Normalised-correlation matching of up to four marker templates inside the mask's "
           "bounding box.",
           [
               _p("templates", "templates", (), maximum=4,
                 help="Template images (PNG, paths relative to the preset) with the centre and "
                 "size they were cut at."),
               _p("threshold", "float", 0.7, -1.0, 1.0, 0.01,
                 help="Minimum normalised correlation of a candidate."),
               _p("roi_margin_px", "int", 4, 0, 200, 1, unit="px",
                 help="Margin added around the mask's bounding box for the search."),
           ]),
    _stage("blobs", "Blob detection",
           "OpenCV SimpleBlobDetector for dark blobs inside the mask.",
           [
               _p("threshold_range", "range", (10, 200), 0, 255, 1, unit="gray levels",
                 integer=True, help="Binarisation thresholds from low to high."),
               _p("threshold_step", "int", 10, 1, 255, 1, unit="gray levels",
                 help="Step between binarisation thresholds."),
               _p("area_range", "range", (3.0, 100.0), 0.0, 10000.0, 1.0, unit="px²",
                 help="Blob area range."),
               _p("min_circularity", "float", 0.5, 0.0, 1.0, 0.01,
                 help="Minimum circularity 4πA/P² (1 = disc)."),
               _p("max_circularity", "float", 1.0, 0.0, 1.0, 0.01, required=False, tunable=False,
                 help="Maximum circularity (inclusive; 1 = no upper limit)."),
               _p("min_convexity", "float", 0.6, 0.0, 1.0, 0.01,
                 help="Minimum convexity A / A(convex hull)."),
               _p("max_convexity", "float", 1.0, 0.0, 1.0, 0.01, required=False, tunable=False,
                 help="Maximum convexity (inclusive; 1 = no upper limit)."),
               _p("min_inertia", "float", 0.3, 0.0, 1.0, 0.01,
                 help="Minimum inertia ratio (1 = round, 0 = a line)."),
               _p("max_inertia", "float", 1.0, 0.0, 1.0, 0.01, required=False, tunable=False,
                 help="Maximum inertia ratio (inclusive; 1 = no upper limit)."),
               _p("min_repeatability", "int", 2, 1, 50, 1,
                 help="A blob must be found at this many thresholds (a depth of about "
                 "this x step gray levels)."),
               _p("min_score", "float", 0.0, 0.0, 1.0, 0.01,
                 help="Minimum void depth relative to its surroundings' level."),
           ],
           ordered=(("min_circularity", "max_circularity"), ("min_convexity", "max_convexity"),
                    ("min_inertia", "max_inertia"))),
    _stage("dog", "Local-contrast voids (DoG)",
           "Dark spots as local maxima of a difference of Gaussians (large blur minus small "
           "blur) or of the image's curvature, in and near the mask; finds faint voids in an "
           "uneven lumen and voids on the wall. Optional tests in noise units (response, "
           "curvature) and against the lumen level (depth) keep the wall and noise out.",
           [
               _p("sigma_small_px", "float", 0.7, 0.3, 10.0, 0.1, unit="px",
                 help="Standard deviation of the small Gaussian (about the void's radius / 1.4)."),
               _p("sigma_large_px", "float", 2.0, 0.5, 30.0, 0.1, unit="px",
                 help="Standard deviation of the large Gaussian (the surroundings' level)."),
               _p("threshold", "float", 6.0, 0.0, 255.0, 0.5, unit="gray levels",
                 help="Least DoG response (how much darker than its surroundings) of a candidate."),
               _p("min_separation_px", "int", 2, 1, 20, 1, unit="px",
                 help="A candidate is the largest value of the peak map within this many px "
                 "along x and y."),
               _p("max_elongation", "float", 10.0, 1.0, 100.0, 0.5,
                 help="Largest ratio of the peak map's principal curvatures at a candidate "
                 "(1 = round spot; larger lets ridges along dark lines, such as a wall's rim, "
                 "through)."),
               _p("image", "choice", "masked", choices=("masked", "input"),
                 required=False,
                 help="Image searched: the masked image (after the second pass) or the chain's "
                 "input frame, whose lumen edge is untouched."),
               _p("peak_map", "choice", "dog", choices=("dog", "curvature"),
                 required=False,
                 help="Candidates are the local maxima of the DoG response or of the image's "
                 "smaller principal curvature."),
               _p("min_snr", "float", 0.0, 0.0, 50.0, 0.1, unit="noise sd",
                 required=False,
                 help="Least DoG response in units of its noise spread inside the lumen (0 = no test)."),
               _p("curvature_sigma_px", "float", 1.0, 0.3, 10.0, 0.1, unit="px",
                 required=False,
                 help="Blur before the curvature is measured."),
               _p("min_curvature_snr", "float", 0.0, 0.0, 50.0, 0.1, unit="noise sd",
                 required=False,
                 help="Least smaller principal curvature in units of its noise spread inside the "
                 "lumen: a spot curves in every direction, an edge or a wall line in one only "
                 "(0 = no test)."),
               _p("max_depth", "float", 1.0, 0.0, 1.0, 0.01,
                 required=False,
                 help="Largest fraction of the lumen level around it a void may remove; darker "
                 "spots are wall or background (1 = no test)."),
               _p("lumen_grow_px", "int", 0, 0, 10, 1, unit="px", required=False,
                 help="Grow the fill by up to this many px into bright neighbours before the "
                 "search (the rim along the wall a mask from edges leaves out), measured on the "
                 "searched image: meant for image = input; 0 = off."),
               _p("lumen_grow_level", "float", 0.5, 0.0, 1.0, 0.01, required=False,
                 help="Bright means at least this fraction of the lumen's median gray level in "
                 "the searched image."),
               _p("search_margin_px", "int", 0, 0, 20, 1, unit="px",
                 required=False,
                 help="Candidates may lie this far outside the mask (voids on the wall)."),
               _p("refine", "choice", "parabola", choices=("parabola", "centroid"),
                 required=False,
                 help="Sub-pixel centre: a parabola through the peak, or the void's dark centroid "
                 "within the mask (the wall beside a void does not pull it)."),
           ],
           default_enabled=False, required=False, ordered=(("sigma_small_px", "sigma_large_px"),),
           strict_order=True),
    _stage("motion", "Moving voids",
           "Dark spots the recent frames did not have (frames in order): this frame against the "
           "brightest of the previous ones at each pixel, in noise units. The wire moves and the "
           "scene stays put, so this finds voids on the wall and does not fire on bubbles or clips "
           "that stay put.",
           [
               _p("frames", "int", 6, 1, 30, 1, unit="frames",
                 help="Previous frames whose brightest value at each pixel is the background."),
               _p("min_frames", "int", 3, 1, 30, 1, unit="frames",
                 help="Fewer previous frames than this (the scan's start): no search."),
               _p("threshold", "float", 8.0, 0.0, 100.0, 0.5, unit="noise sd",
                 help="Least darkening against the background, in units of its spread inside "
                      "the lumen."),
               _p("sigma_px", "float", 1.0, 0.3, 5.0, 0.1, unit="px",
                 help="Gaussian blur of frame and background before they are compared."),
               _p("min_separation_px", "int", 2, 1, 20, 1, unit="px",
                 help="A candidate is the largest darkening within this many px along x and y."),
               _p("search_margin_px", "int", 2, 0, 20, 1, unit="px",
                 help="Candidates may lie this far outside the mask (voids on the wall)."),
               _p("static_below", "float", 0.0, 0.0, 100.0, 0.5, unit="noise sd", required=False,
                 help="Grouped markers darkened less than this against the background are dropped "
                      "as spots staying put (bubbles, clips), when most markers darkened by the "
                      "threshold (the wire moved); 0 drops none."),
           ],
           default_enabled=False, required=False, ordered=(("min_frames", "frames"), ("static_below", "threshold"))),
    _stage("grouping", "Grouping",
           "Candidates closer than a distance are one marker at their score-weighted centroid, optionally "
           "moved to its void's detrended dark centroid.",
           [
               _p("distance", "float", 2.0, 0.0, 50.0, 0.1,
                 help="Candidates closer than this are one marker (unit below)."),
               _p("unit", "choice", "mm", choices=("mm", "px"),
                 help="Unit of the grouping distance."),
               _p("refine", "choice", "none", choices=("none", "detrended_centroid"), required=False,
                 help="Then move each marker: none, or to its void's dark centroid in the input frame "
                      "over a plane fitted to the lumen around it (not pulled towards the wall where the "
                      "lumen's signal slopes down to it)."),
               _p("refine_radius_px", "float", 1.5, 1.0, 4.0, 0.1, unit="px", required=False,
                 help="Refinement: the void's pixels within this distance of the marker (plus a 0.5 px "
                      "soft edge) form the centroid."),
               _p("refine_ring_width_px", "float", 2.2, 1.0, 6.0, 0.1, unit="px", required=False,
                 help="Refinement: the plane is fitted to the lumen in a ring this wide beyond the "
                      "centroid's disc."),
               _p("refine_min_roundness", "float", 0.0, 0.0, 1.0, 0.05, required=False,
                 help="Refinement: markers whose dark weights are less round than this (smaller over "
                      "larger second moment; a dark wall line is near 0) are dropped; 0 keeps all."),
           ]),
    _stage("tracking", "Tracking",
           "The previous frame as a prior (frames in order): markers it had and this frame lacks are "
           "looked for where the wire's shift took them, with a weaker contrast test; spots that stay "
           "put while the wire moves are static voids, not markers, and are dropped. Placement radius, "
           "ring and roundness come from the grouping stage.",
           [
               _p("match_px", "float", 4.0, 1.0, 20.0, 0.5, unit="px",
                 help="Markers of two frames at most this far apart are the same marker (for the "
                      "wire's shift and for spots staying put)."),
               _p("gate_px", "float", 3.0, 0.5, 10.0, 0.5, unit="px",
                 help="A previous marker is missing when no marker lies this close to where the "
                      "wire's shift took it; a recovered one must lie this far from every other."),
               _p("min_peak", "float", 1.0, 0.0, 10.0, 0.1, unit="noise sd",
                 help="Recovery: the void's darkest pixel this far below the lumen's plane, in "
                      "units of the lumen's noise around it."),
               _p("min_mean", "float", 0.5, 0.0, 10.0, 0.1, unit="noise sd",
                 help="Recovery: the void's mean depth below the plane over the placement's "
                      "disc, in noise units."),
               _p("min_depth", "float", 0.0, 0.0, 1.0, 0.01, required=False,
                 help="Recovery: the void's darkest pixel at least this fraction of the lumen's "
                      "level below the plane (a void the wire still makes, not a faint trace of a "
                      "marker leaving the slice); 0 is no test."),
               _p("min_age", "int", 2, 1, 20, 1, unit="frames",
                 help="Recovery: only markers detected in at least this many frames (followed from "
                      "frame to frame) are looked for once missing."),
               _p("max_coast", "int", 20, 0, 100, 1, unit="frames",
                 help="Recovery: a marker is recovered at most this many frames in a row without "
                      "being detected; 0 recovers none."),
               _p("still_px", "float", 0.7, 0.0, 5.0, 0.1, unit="px",
                 help="Static voids: a marker that moved at most this far while two or more "
                      "others moved is a sighting of a spot staying put."),
               _p("moved_px", "float", 1.5, 0.1, 20.0, 0.1, unit="px",
                 help="Static voids: markers that moved this far count as the wire moving."),
               _p("static_reach_px", "float", 1.5, 0.1, 10.0, 0.1, unit="px",
                 help="Static voids: sightings this close are one spot, and markers this close "
                      "to a confirmed spot are dropped."),
               _p("static_confirm", "int", 2, 0, 20, 1,
                 help="Static voids: sightings of one spot before its markers are dropped; 0 "
                      "never drops."),
           ],
           default_enabled=False, required=False, ordered=(("still_px", "moved_px"),), strict_order=True),
    _stage("wire", "Wire",
           "Keeps the markers of the main chain, orders them along the wire from the tip and fits "
           "a spline through them.",
           [
               _p("samples_per_gap", "int", 10, 1, 100, 1,
                 help="Spline samples per gap between neighbouring markers."),
               _p("degree", "choice", 2, choices=(1, 2, 3), help="Spline degree."),
               _p("max_gap_mm", "float", 0.0, 0.0, 200.0, 1.0, unit="mm",
                 help="Markers are linked when closer than this; only the largest linked group "
                 "is the wire (drops isolated false markers); 0 = keep all."),
               _p("border_margin_px", "float", 0.0, 0.0, 20.0, 0.5, unit="px", required=False,
                 help="Markers centred closer than this to the frame's edge are left out: the edge "
                 "cuts their void, so its centre is not known (0 = keep all)."),
               _p("off_path", "choice", "keep", choices=("keep", "drop"), required=False,
                 help="Markers of the group that are not on the wire's path (side branches of "
                 "the tree that orders them, or ahead of a large tip marker; usually false "
                 "detections): kept among the detections or dropped."),
               _p("ends", "choice", "farthest", choices=("farthest", "straightest"), required=False,
                 help="Which marker ends the wire where several hang from the next-to-last one: the "
                 "farthest (the ordering tree's longest path) or the one turning least from the "
                 "wire's direction."),
           ]),
    _stage("walls", "Wall distance",
           "Distance from the wire to the vessel wall along sparse rays (or the exact EDT).",
           [
               _p("method", "choice", "sparse_rays", choices=("sparse_rays", "exact"),
                 help="Sparse rays (fast) or the exact Euclidean distance transform."),
               _p("n_angles", "int", 12, 4, 72, 1, help="Number of rays (sparse rays only)."),
               _p("max_radius_px", "float", 64.0, 1.0, 1000.0, 1.0, unit="px",
                 help="Rays stop after this distance (sparse rays only)."),
               _p("step_px", "float", 0.5, 0.1, 5.0, 0.1, unit="px",
                 help="Sampling step along a ray (sparse rays only)."),
           ]),
    _stage("tip", "Tip angle",
           "Angle between the wire and the vessel wall in a box around the tip.",
           [
               _p("box_width_px", "float", 24.0, 2.0, 200.0, 1.0, unit="px",
                 help="Box width across the wire."),
               _p("box_height_px", "float", 24.0, 2.0, 200.0, 1.0, unit="px",
                 help="Box length along the wire."),
           ]),
    _stage("risk", "Risk",
           "Colours the wire green (safe) to yellow (medium) to red (danger) by wall distance.",
           [
               _p("danger_mm", "float", 1.0, 0.0, 50.0, 0.1, unit="mm",
                 help="At or below this distance: red."),
               _p("medium_mm", "float", 2.5, 0.0, 50.0, 0.1, unit="mm",
                 help="At this distance: yellow."),
               _p("safe_mm", "float", 4.0, 0.0, 50.0, 0.1, unit="mm",
                 help="At or above this distance: green."),
           ],
           ordered=(("danger_mm", "medium_mm", "safe_mm"),), strict_order=True),
)

STAGE_NAMES: tuple[str, ...] = tuple(s.name for s in SCHEMA)
_STAGES = {s.name: s for s in SCHEMA}


def stage_by_name(name: str) -> Stage:
    """The :class:`Stage` called ``name``; ``KeyError`` naming the known stages otherwise."""
    try:
        return _STAGES[name]
    except KeyError:
        raise KeyError(f"unknown stage {name!r} (known: {', '.join(STAGE_NAMES)})") from None


def param_by_path(path: str) -> Param:
    """The :class:`Param` at ``"stage.name"``; ``KeyError`` with a readable message otherwise.
    ``"stage.enabled"`` is not a :class:`Param` (see :func:`enabled_param`)."""
    stage_name, _, name = path.partition(".")
    if not name:
        raise KeyError(f"{path!r} is not of the form stage.name")
    stage = stage_by_name(stage_name)
    if name == "enabled":
        return enabled_param(stage_name)
    try:
        return stage.param(name)
    except KeyError:
        raise KeyError(
            f"unknown parameter {path!r} (stage {stage_name} has: enabled, {', '.join(stage.names)})"
        ) from None


def enabled_param(stage_name: str) -> Param:
    """The on/off switch of a stage as a ``bool`` :class:`Param` (``"stage.enabled"``)."""
    stage = stage_by_name(stage_name)
    return Param(stage.name, "enabled", "bool", stage.default_enabled,
                 help=f"Run the {stage.label.lower()} stage; off passes its input through.")


@dataclass(frozen=True)
class SearchDim:
    """One dimension of the tuning search space: the ``path`` and its :class:`Param`."""

    path: str
    param: Param

    @property
    def values(self) -> tuple | None:
        """The finite set of values for ``choice`` and ``bool``; ``None`` for numeric kinds."""
        if self.param.kind == "bool":
            return (False, True)
        if self.param.kind == "choice":
            return self.param.choices
        return None


def search_space(stages: tuple[str, ...] | None = None) -> tuple[SearchDim, ...]:
    """The tunable parameters (kinds in :data:`TUNABLE_KINDS`, not declared
    ``tunable=False``), in chain order, with their ranges and steps; ``stages`` restricts them
    to those stages. Stage on/off switches are included as ``bool`` dimensions for stages that
    can be switched off."""
    out = []
    for stage in SCHEMA:
        if stages is not None and stage.name not in stages:
            continue
        if stage.can_disable:
            out.append(SearchDim(f"{stage.name}.enabled", enabled_param(stage.name)))
        out.extend(SearchDim(p.path, p) for p in stage.params if p.kind in TUNABLE_KINDS and p.tunable)
    return tuple(out)
