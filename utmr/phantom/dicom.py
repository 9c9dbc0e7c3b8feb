"""Writing a phantom as a DICOM series (one MR Image Storage file per frame) plus ``truth.json``.

Files are ``IM_0001``, ``IM_0002``, ... (no extension, like the scanner export in the shared
data), Explicit VR Little Endian, 16 bits allocated and 12 stored, with a Philips-like
``RescaleSlope``. UIDs are derived from the scenario, seed and config, so the same phantom
always gets the same UIDs. The folder is built under a temporary name and renamed into place.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from utmr.atomic import atomic_directory, atomic_write_bytes
from utmr.phantom.generate import Phantom, frame_window, sequence_name, sequence_variant

TRUTH_NAME = "truth.json"
STUDY_DATE = "20240101"
START_SECONDS = 12 * 3600.0  # first frame at 12:00:00


def _tm(seconds: float) -> str:
    """DICOM TM ``HHMMSS.FFFFFF`` for seconds since midnight."""
    hours, rest = divmod(seconds, 3600.0)
    minutes, secs = divmod(rest, 60.0)
    return f"{int(hours):02d}{int(minutes):02d}{secs:09.6f}"


def _ds(value: float) -> str:
    """A decimal string (at most 16 characters) that reads back as ``value`` where it can."""
    text = repr(float(value))
    return text if len(text) <= 16 else f"{value:.10g}"


def _datasets(phantom: Phantom):
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian, MRImageStorage, PYDICOM_IMPLEMENTATION_UID, generate_uid

    c = phantom.config
    identity = ["utmr.phantom", c.scenario, str(c.seed), repr(c)]
    study_uid = generate_uid(entropy_srcs=identity + ["study"])
    series_uid = generate_uid(entropy_srcs=identity + ["series"])
    frame_of_reference = generate_uid(entropy_srcs=identity + ["frame of reference"])
    rows, cols = phantom.frames.shape[1:]
    slope, intercept = phantom.rescale
    rescaled = phantom.rescaled()
    for i, (position, orientation) in enumerate(phantom.geometry()):
        sop_uid = generate_uid(entropy_srcs=identity + ["image", str(i)])
        meta = FileMetaDataset()
        meta.MediaStorageSOPClassUID = MRImageStorage
        meta.MediaStorageSOPInstanceUID = sop_uid
        meta.TransferSyntaxUID = ExplicitVRLittleEndian
        meta.ImplementationClassUID = PYDICOM_IMPLEMENTATION_UID
        ds = Dataset()
        ds.file_meta = meta
        ds.SpecificCharacterSet = "ISO_IR 100"
        ds.ImageType = ["ORIGINAL", "PRIMARY", f"M_{sequence_name(c)}", "M", sequence_name(c)]
        ds.SOPClassUID = MRImageStorage
        ds.SOPInstanceUID = sop_uid
        time = _tm(START_SECONDS + i * phantom.frame_interval_s)
        ds.StudyDate = ds.SeriesDate = ds.AcquisitionDate = ds.ContentDate = STUDY_DATE
        ds.StudyTime = ds.SeriesTime = _tm(START_SECONDS)
        ds.AcquisitionTime = ds.ContentTime = time
        ds.Modality = "MR"
        ds.Manufacturer = "utmr"
        ds.ManufacturerModelName = "synthetic phantom"
        ds.InstitutionName = "utmr"
        ds.StudyDescription = "utmr synthetic guidewire phantom"
        ds.SeriesDescription = phantom.series_description
        ds.ProtocolName = c.scenario
        ds.PatientName = "UTMR^PHANTOM"
        ds.PatientID = f"utmr-phantom-{c.seed}"
        ds.PatientSex = "O"
        ds.BodyPartExamined = "ABDOMEN"
        ds.ScanningSequence = c.sequence
        ds.SequenceVariant = sequence_variant(c)
        ds.ScanOptions = ""
        ds.MRAcquisitionType = "2D"
        ds.SequenceName = sequence_name(c)
        ds.SliceThickness = f"{c.slice_thickness_mm:g}"
        ds.RepetitionTime = f"{c.repetition_time_ms:g}"
        ds.EchoTime = f"{c.echo_time_ms:g}"
        ds.NumberOfAverages = "1"
        ds.ImagingFrequency = f"{42.577478 * c.field_strength_t:.6f}"
        ds.ImagedNucleus = "1H"
        ds.EchoNumbers = "1"
        ds.MagneticFieldStrength = f"{c.field_strength_t:g}"
        ds.NumberOfPhaseEncodingSteps = str(cols)
        ds.EchoTrainLength = str(c.echo_train_length)
        ds.PercentSampling = "100"
        ds.PercentPhaseFieldOfView = f"{100.0 * cols * c.pixel_spacing_mm[1] / (rows * c.pixel_spacing_mm[0]):.4f}"
        ds.PixelBandwidth = f"{c.pixel_bandwidth_hz:g}"
        ds.AcquisitionMatrix = [0, rows, cols, 0]
        ds.InPlanePhaseEncodingDirection = "ROW"
        ds.FlipAngle = f"{c.flip_angle_deg:g}"
        ds.PatientPosition = "HFS"
        ds.StudyInstanceUID = study_uid
        ds.SeriesInstanceUID = series_uid
        ds.StudyID = "1"
        ds.SeriesNumber = "1"
        ds.AcquisitionNumber = "1"
        ds.InstanceNumber = str(i + 1)
        ds.TemporalPositionIdentifier = str(i + 1)
        ds.NumberOfTemporalPositions = str(phantom.n_frames)
        ds.ImagePositionPatient = [f"{v:.6g}" for v in position]
        ds.ImageOrientationPatient = [f"{v:g}" for v in orientation]
        ds.FrameOfReferenceUID = frame_of_reference
        ds.PositionReferenceIndicator = ""
        ds.SliceLocation = f"{c.slice_offset_mm:g}"
        ds.SamplesPerPixel = 1
        ds.PhotometricInterpretation = "MONOCHROME2"
        ds.Rows = rows
        ds.Columns = cols
        ds.PixelSpacing = [f"{v:g}" for v in phantom.pixel_spacing_mm]
        ds.BitsAllocated = 16
        ds.BitsStored = c.bits_stored
        ds.HighBit = c.bits_stored - 1
        ds.PixelRepresentation = 0
        center, width = frame_window(rescaled[i])
        ds.WindowCenter = f"{center:g}"
        ds.WindowWidth = f"{width:g}"
        ds.RescaleIntercept = f"{intercept:g}"
        ds.RescaleSlope = _ds(slope)
        ds.RescaleType = "normalized"
        ds.PixelData = np.ascontiguousarray(phantom.frames[i], dtype="<u2").tobytes()
        yield phantom.sources[i], ds


def scan_name(phantom: Phantom, out_dir: str | Path) -> str:
    """The name :func:`utmr.scan.read_scan` gives the series written to ``out_dir``:
    ``"<folder name>:<SeriesDescription>"``."""
    return f"{Path(out_dir).name}:{phantom.series_description}"


def write_phantom(phantom: Phantom, out_dir: str | Path, *, force: bool = False) -> Path:
    """Write ``phantom`` to ``out_dir`` as ``IM_0001``... and ``truth.json``; returns the folder.

    The truth's ``scan`` is :func:`scan_name`, the name the series gets when read back from
    ``out_dir`` (so ``utmr compare`` sees that truth and detections are for one scan).

    All or nothing: the folder is built under a temporary name and renamed into place. A
    non-empty ``out_dir`` is refused (:class:`utmr.errors.UtmrError`) unless ``force``.
    """
    from utmr.points import save_points

    target = Path(out_dir)
    with atomic_directory(target, force=force) as tmp:
        for name, ds in _datasets(phantom):
            buffer = io.BytesIO()
            ds.save_as(buffer, enforce_file_format=True)
            atomic_write_bytes(tmp / name, buffer.getvalue())
        save_points(phantom.truth_points(scan_name=scan_name(phantom, target)), tmp / TRUTH_NAME)
    return target
