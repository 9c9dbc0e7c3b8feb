"""Truth points as 3D Slicer markups (``.mrk.json``, schema v1.0.3), in LPS millimetres.

A pixel position ``[x, y]`` (x = column, y = row, centre of the top-left pixel at ``(0, 0)``)
of a frame maps to the patient position (DICOM PS3.3 C.7.6.2.1.1)::

    P = ImagePositionPatient + x * col_spacing * F_row + y * row_spacing * F_col

where ``ImageOrientationPatient = [F_row (3), F_col (3)]``: ``F_row`` is the direction of
increasing column index (along a row), ``F_col`` that of increasing row index, and
``PixelSpacing = [row_spacing, col_spacing]`` in mm (``row_spacing`` is the distance between
rows, i.e. along ``F_col``). ``ImagePositionPatient`` is the centre of the top-left pixel, which
is why pixel coordinates with the same origin go in unchanged. Slicer opens the file over the
same DICOM series and shows each point where it was placed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from utmr.atomic import atomic_write_text, refuse_existing
from utmr.errors import UtmrError
from utmr.points import PointsFile, check_matches_scan

MARKUPS_SCHEMA = (
    "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/"
    "Schema/markups-schema-v1.0.3.json#"
)


class SlicerExportError(UtmrError):
    """Labels that cannot be written as Slicer markups (no geometry, nothing labelled)."""


def pixel_to_lps(xy, *, position, orientation, spacing_mm) -> np.ndarray:
    """LPS positions in mm ``(k, 3)`` of pixel points ``xy`` ``(k, 2)`` [x, y] of one frame.

    ``position``: ImagePositionPatient (3,), mm. ``orientation``: ImageOrientationPatient (6,),
    row then column direction cosines. ``spacing_mm``: ``(row_spacing, col_spacing)`` in mm.
    """
    points = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    ipp = np.asarray(position, dtype=np.float64).reshape(3)
    iop = np.asarray(orientation, dtype=np.float64).reshape(6)
    row_spacing, col_spacing = (float(v) for v in spacing_mm)
    along_row, along_col = iop[:3], iop[3:]
    return (
        ipp[None, :]
        + points[:, :1] * col_spacing * along_row[None, :]
        + points[:, 1:2] * row_spacing * along_col[None, :]
    )


def markups_document(
    points: PointsFile,
    geometry: Sequence,
    *,
    spacing_mm: Sequence[float],
    frames: Sequence[int] | None = None,
    name: str | None = None,
) -> dict:
    """The ``.mrk.json`` document of the labelled points of ``frames`` (default: all frames).

    ``geometry``: one :class:`~utmr.scan.FrameGeometry` per frame (``.position``,
    ``.orientation``). Unlabelled frames are left out (their points are not truth). Each control
    point is labelled ``F<frame>-<n>`` and its description names the frame, its source file,
    the pixel position and the point's origin. One Fiducial list holds every point.
    """
    indices = range(points.n_frames) if frames is None else [int(i) for i in frames]
    control_points = []
    for i in indices:
        if not 0 <= i < points.n_frames:
            raise SlicerExportError(f"frame {i} is out of range 0..{points.n_frames - 1}")
        frame = points.frames[i]
        if not frame.labelled or not len(frame.points):
            continue
        geo = geometry[i] if i < len(geometry) else None
        if geo is None:
            raise SlicerExportError(
                f"frame {i} ({frame.source}): no ImagePositionPatient/ImageOrientationPatient; "
                "Slicer markups need the DICOM geometry"
            )
        lps = pixel_to_lps(frame.points, position=geo.position, orientation=geo.orientation, spacing_mm=spacing_mm)
        origin = frame.extra.get("origin") or ["hand"] * len(frame.points)
        for j, ((x, y), p) in enumerate(zip(frame.points, lps)):
            control_points.append(
                {
                    "id": str(len(control_points) + 1),
                    "label": f"F{i}-{j + 1}",
                    "description": f"frame {i} ({frame.source}) pixel [{x:.3f}, {y:.3f}] {origin[j]}",
                    "associatedNodeID": "",
                    "position": [float(v) for v in p],
                    "selected": True,
                    "locked": False,
                    "visibility": True,
                    "positionStatus": "defined",
                }
            )
    if not control_points:
        raise SlicerExportError(f"points for {points.scan!r}: no labelled points to export")
    return {
        "@schema": MARKUPS_SCHEMA,
        "markups": [
            {
                "type": "Fiducial",
                "name": name or f"{points.scan} truth",
                "coordinateSystem": "LPS",
                "coordinateUnits": "mm",
                "locked": False,
                "fixedNumberOfControlPoints": False,
                "labelFormat": "%N-%d",
                "lastUsedControlPointNumber": len(control_points),
                "controlPoints": control_points,
                "measurements": [],
                "display": {
                    "visibility": True,
                    "opacity": 1.0,
                    "color": [1.0, 0.5, 0.0],
                    "selectedColor": [1.0, 0.5, 0.0],
                    "pointLabelsVisibility": True,
                    "glyphType": "Sphere3D",
                    "glyphScale": 1.5,
                },
            }
        ],
    }


def export_markups(
    points: PointsFile,
    scan,
    path: str | os.PathLike,
    *,
    frames: Sequence[int] | None = None,
    force: bool = False,
) -> Path:
    """Write the labelled points of ``frames`` of ``scan`` to ``path`` as Slicer markups.

    The points must match ``scan`` (size, spacing, frames) and the scan must carry DICOM
    geometry (a PNG folder has none: refused). Atomic; an existing file is refused unless
    ``force``.
    """
    target = Path(path)
    check_matches_scan(points, scan)
    if scan.geometry is None:
        raise SlicerExportError(
            f"{scan.name}: the scan has no patient geometry (ImagePositionPatient, "
            "ImageOrientationPatient): a PNG folder cannot be placed in Slicer; open the DICOM series"
        )
    doc = markups_document(points, scan.geometry, spacing_mm=scan.pixel_spacing_mm, frames=frames)
    refuse_existing(target, force)
    return atomic_write_text(target, json.dumps(doc, indent=2) + "\n")
