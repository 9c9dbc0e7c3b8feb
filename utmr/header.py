"""The scan parameters a user checks before tuning, as rows for a table (``utmr header``, GUI)."""

from __future__ import annotations

from typing import Any

from utmr.scan import Scan

# (key in Scan.header, label shown to people, unit)
HEADER_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("manufacturer", "Manufacturer", ""),
    ("model", "Model", ""),
    ("field_strength_t", "Field strength", "T"),
    ("series_description", "Series description", ""),
    ("sequence", "Sequence", ""),
    ("slice_thickness_mm", "Slice thickness", "mm"),
    ("repetition_time_ms", "TR", "ms"),
    ("echo_time_ms", "TE", "ms"),
    ("flip_angle_deg", "Flip angle", "deg"),
    ("pixel_spacing_mm", "Pixel spacing (row x col)", "mm"),
    ("matrix", "Matrix (rows x cols)", ""),
    ("field_of_view_mm", "Field of view (rows x cols)", "mm"),
    ("n_frames", "Frames", ""),
    ("frame_interval_s", "Frame interval", "s"),
    ("bits_stored", "Bits stored", ""),
)


def _format(value: Any, unit: str) -> str:
    if value is None or value == "":
        return "-"
    if isinstance(value, (list, tuple)):
        text = " x ".join(_format(v, "") for v in value)
    elif isinstance(value, float):
        text = f"{value:.4g}"
    else:
        text = str(value)
    return f"{text} {unit}".strip()


def header_document(scan: Scan) -> dict[str, Any]:
    """The header summary for scripts (``utmr header --json``): the fields plus the series window."""
    doc = {key: scan.header.get(key) for key, _, _ in HEADER_FIELDS}
    doc["window"] = {"center": scan.window.center, "width": scan.window.width}
    doc["skipped_files"] = [{"file": name, "reason": why} for name, why in scan.skipped]
    doc["warnings"] = list(scan.header.get("warnings", []))
    return doc


def header_rows(scan: Scan) -> list[tuple[str, str]]:
    """``(label, formatted value)`` rows for people: the terminal table and the GUI's header table."""
    rows = [(label, _format(scan.header.get(key), unit)) for key, label, unit in HEADER_FIELDS]
    rows.append(("Series window (center / width)", f"{scan.window.center:.4g} / {scan.window.width:.4g}"))
    rows.extend(("Skipped file", f"{name}: {why}") for name, why in scan.skipped)
    rows.extend(("Warning", text) for text in scan.header.get("warnings", []))
    return rows


def format_table(rows: list[tuple[str, str]]) -> str:
    """Two aligned columns of text."""
    width = max(len(label) for label, _ in rows)
    return "\n".join(f"{label:<{width}}  {value}" for label, value in rows)
