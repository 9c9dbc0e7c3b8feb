"""Presets with the templates cut in the workbench, without Qt.

A template cut from a frame is written at once as a PNG in a per-run folder
(:func:`store_template`) and referenced by its absolute path. Saving a preset copies every
template that is not yet beside it into ``<preset stem>_templates/`` next to the preset file
(``templates_1.png`` ...) and writes the preset with paths relative to it
(:func:`save_preset_with_templates`), so the preset and its templates travel together.
"""

from __future__ import annotations

import itertools
import os
import tempfile
from pathlib import Path

import numpy as np

from utmr.atomic import atomic_write_bytes, refuse_existing
from utmr.pipeline.markers import save_template
from utmr.pipeline.params import Params, save_preset
from utmr.pipeline.schema import SCHEMA, TEMPLATE_SIZE_LIMITS, TemplateRef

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
