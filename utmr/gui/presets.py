"""Presets with the templates cut in the workbench, without Qt.

A template cut from a frame is written at once as a PNG in a per-run folder
(:func:`store_template`) and referenced by its absolute path. Saving a preset copies every
template that is not yet beside it into ``<preset stem>_templates/`` next to the preset file
(``templates_1.png`` ...) and writes the preset with paths relative to it
(:func:`save_preset_with_templates`), so the preset and its templates travel together.

A scan opened without a preset asked for gets one that fits it (:func:`choose_preset`): the
current one if its flood-fill seed lies in the frame (and, for a shipped preset, the frame has
the size it was made for), else the first shipped preset of :data:`SHIPPED_FRAMES` that fits,
else the schema defaults.
"""

from __future__ import annotations

import itertools
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from utmr.atomic import atomic_write_bytes, refuse_existing
from utmr.pipeline.markers import save_template
from utmr.phantom.config import PhantomConfig
from utmr.pipeline.params import Params, PresetError, load_preset, save_preset
from utmr.pipeline.schema import SCHEMA, TEMPLATE_SIZE_LIMITS, TemplateRef
from utmr.pipeline.vessel_mask import MaskError, seed_pixel
from utmr.resources import PRESETS_DIR, preset_path

SHIPPED_FRAMES: dict[str, tuple[int, int]] = {
    "phantom": (PhantomConfig.rows, PhantomConfig.cols),
    "kcl": (320, 320),
}
"""The shipped presets a scan may be given, in order, with the frame ``(rows, cols)`` each was
tuned for (the built-in phantom's; the real series ../shared/data/kcl_tse_wire)."""

_store: Path | None = None
_counter = itertools.count(1)


def template_store() -> Path:
    """The folder (created once per run, in the system's temporary folder) for templates cut
    since start-up and not yet saved with a preset."""
    global _store
    if _store is None or not _store.is_dir():
        _store = Path(tempfile.mkdtemp(prefix="utmr-templates-"))
    return _store


def template_size(x0: float, y0: float, x1: float, y1: float) -> int:
    """Side (px, odd, within the schema's template limits) of a template for a dragged box with
    corners ``(x0, y0)``, ``(x1, y1)`` in image coordinates."""
    side = int(round(max(abs(x1 - x0), abs(y1 - y0))))
    if side % 2 == 0:
        side += 1
    lo, hi = TEMPLATE_SIZE_LIMITS  # both odd
    return min(max(side, lo), hi)


def store_template(template: np.ndarray, center_xy: tuple[float, float], size_px: int) -> TemplateRef:
    """Write ``template`` (2-D uint8) to :func:`template_store`; returns its reference."""
    path = template_store() / f"cut_{os.getpid()}_{next(_counter)}.png"
    save_template(path, np.ascontiguousarray(template, dtype=np.uint8))
    return TemplateRef(str(path), (float(center_xy[0]), float(center_xy[1])), int(size_px))


def templates_folder(preset_path: str | os.PathLike) -> Path:
    """``<folder>/<stem>_templates`` for the preset at ``preset_path``."""
    p = Path(preset_path)
    return p.parent / f"{p.stem}_templates"


def save_preset_with_templates(params: Params, path: str | os.PathLike, *, force: bool = False,
                               name: str | None = None) -> Params:
    """Save ``params`` to ``path`` with its templates copied beside it; returns the parameters as
    saved (template paths pointing at the copies). Refuses an existing preset or template file
    unless ``force``."""
    target = Path(path).resolve()
    refuse_existing(target, force)
    folder = templates_folder(target)
    changes: dict[str, tuple[TemplateRef, ...]] = {}
    writes: list[tuple[Path, bytes]] = []
    for stage in SCHEMA:
        for param in stage.params:
            if param.kind != "templates":
                continue
            refs = params[stage.name][param.name]
            copied = []
            for i, ref in enumerate(refs, 1):
                destination = folder / f"{param.name}_{i}.png"
                if Path(ref.path).resolve() != destination:
                    writes.append((destination, Path(ref.path).read_bytes()))
                copied.append(TemplateRef(str(destination), ref.center, ref.size))
            if refs:
                changes[param.path] = tuple(copied)
    for destination, _ in writes:
        refuse_existing(destination, force)
    for destination, data in writes:
        atomic_write_bytes(destination, data)
    saved = params.replace(changes) if changes else params
    save_preset(saved, target, force=force, name=name)
    return saved


@dataclass(frozen=True)
class PresetChoice:
    """The preset for a scan: ``params`` from ``path`` (None: the schema defaults) called
    ``name``; ``kept`` when it is the current one; ``why`` says why, for the user."""

    params: Params
    path: Path | None
    name: str
    kept: bool
    why: str


def _frame_text(shape: tuple[int, int]) -> str:
    """``"132 x 192"`` (width x height) for a frame of ``(rows, cols)``."""
    return f"{shape[1]} x {shape[0]}"


def seed_problem(params: Params, shape: tuple[int, int]) -> str | None:
    """Why the flood-fill seed of ``params`` cannot be used on frames of ``(rows, cols)``
    ``shape`` (it lies outside), None if it can (or is automatic, or its stage is off)."""
    seed = params["mask"]["seed"]
    if seed is None or not params.enabled("mask"):
        return None
    try:
        seed_pixel(seed, shape)
    except MaskError:
        return f"the flood-fill seed ({seed[0]:g}, {seed[1]:g}) lies outside the {_frame_text(shape)} frame"
    return None


def shipped_frame(path: str | os.PathLike | None) -> tuple[int, int] | None:
    """The frame ``(rows, cols)`` the shipped preset at ``path`` was made for, None if ``path``
    is not one of :data:`SHIPPED_FRAMES`."""
    if path is None or Path(path).resolve().parent != PRESETS_DIR.resolve():
        return None
    return SHIPPED_FRAMES.get(Path(path).stem)


def misfit(params: Params, path: str | os.PathLike | None, shape: tuple[int, int]) -> str | None:
    """Why the preset ``params`` (from ``path``) does not fit frames of ``shape``, or None."""
    problem = seed_problem(params, shape)
    made_for = shipped_frame(path)
    if problem is None and made_for is not None and made_for != tuple(shape):
        problem = f"it was made for {_frame_text(made_for)} frames, not {_frame_text(shape)}"
    return problem


def choose_preset(shape: tuple[int, int], current: tuple[Params, Path | None, str] | None) -> PresetChoice:
    """The preset for a scan of frames ``(rows, cols)``: ``current`` (``(params, path, name)``,
    None for no preset) if it fits, else the first shipped preset that fits, else the schema
    defaults (see the module docstring)."""
    if current is not None:
        params, path, name = current
        problem = misfit(params, path, shape)
        if problem is None:
            return PresetChoice(params, path, name, True, f"kept the parameters {name}: they fit the "
                                                          f"{_frame_text(shape)} frame")
        before = f"the parameters {name} do not fit ({problem}); "
    else:
        before = ""
    for name in SHIPPED_FRAMES:
        path = preset_path(name)
        try:
            params = load_preset(path)
        except (PresetError, OSError):
            continue
        if misfit(params, path, shape) is None:
            return PresetChoice(params, path, name, False, f"{before}chose the shipped preset {name}, made for "
                                                           f"{_frame_text(shape)} frames")
    return PresetChoice(Params.defaults(), None, "defaults", False,
                        f"{before}no shipped preset is made for {_frame_text(shape)} frames: the schema defaults")
