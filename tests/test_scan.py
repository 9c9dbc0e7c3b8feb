"""Reading scans: the real shared series, pydicom's test files, built folders, every refusal."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pydicom
import pytest
from pydicom.data import get_testdata_file
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.sequence import Sequence
from pydicom.uid import ExplicitVRLittleEndian, generate_uid

from utmr.scan import Scan, ScanError, Window, list_series, natural_key, read_scan


def pydicom_file(name: str) -> str:
    return get_testdata_file(name)


# ------------------------------------------------------------------------------------- real data


def test_real_series_frames_spacing_times_and_window(kcl_series):
    scan = read_scan(kcl_series)
    assert scan.n_frames == 100
    assert scan.shape == (320, 320)
    assert scan.image_size == (320, 320)
    assert scan.pixel_spacing_mm == (0.9375, 0.9375)
    assert scan.sources[0] == "IM_0011" and scan.sources[-1] == "IM_0110"
    ds = pydicom.dcmread(kcl_series / "IM_0042")
    index = scan.sources.index("IM_0042")
    assert index == int(ds.InstanceNumber) - 1
    expected = ds.pixel_array.astype(np.float32) * np.float32(ds.RescaleSlope) + np.float32(ds.RescaleIntercept)
    np.testing.assert_allclose(scan.frames[index], expected, rtol=1e-6)
    np.testing.assert_array_equal(scan.raw[index], ds.pixel_array)
    assert scan.frames.max() > 2000  # rescaled, not squashed to 8 bits
    assert scan.frame_interval_s == pytest.approx(0.53, abs=0.02)
    assert np.all(np.diff(scan.frame_times_s) > 0)
    centers = [float(pydicom.dcmread(kcl_series / n, stop_before_pixels=True).WindowCenter) for n in scan.sources]
    assert len(set(centers)) > 1  # the header's window changes per frame ...
    assert scan.window.center == pytest.approx(np.median(centers))  # ... one series window does not
    assert scan.header["manufacturer"].startswith("Philips")
    assert scan.header["field_strength_t"] == 3.0
    assert scan.header["repetition_time_ms"] == pytest.approx(536, abs=1)
    assert scan.header["echo_time_ms"] == pytest.approx(35, abs=0.5)
    assert scan.header["slice_thickness_mm"] == 100.0
    assert scan.header["bits_stored"] == 12
    assert scan.geometry is not None and scan.geometry[0].orientation == (1.0, 0.0, 0.0, 0.0, 0.0, -1.0)


def test_series_display_uses_one_window_for_every_frame(kcl_series):
    scan = read_scan(kcl_series)
    a, b = scan.display(0), scan.display(50)
    assert a.dtype == np.uint8 and a.shape == (320, 320)
    np.testing.assert_array_equal(b, scan.window.apply(scan.frames[50]))


def test_folder_with_extensions_reads_the_same(kcl_series, tmp_path):
    for name in ("IM_0013", "IM_0011", "IM_0012"):
        shutil.copy(kcl_series / name, tmp_path / f"{name}.dcm")
    scan = read_scan(tmp_path)
    assert scan.sources == ["IM_0011.dcm", "IM_0012.dcm", "IM_0013.dcm"]


# ----------------------------------------------------------------------------------- frame order


def _mr_dataset(sop_class_uid: str) -> Dataset:
    """An empty MR dataset of the given SOP class with fresh UIDs and file meta."""
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = sop_class_uid
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = sop_class_uid
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "MR"
    return ds


def _write_frame(path, *, instance, time, series_uid, rows=8, cols=8, value=0, description="built"):
    ds = _mr_dataset("1.2.840.10008.5.1.4.1.1.4")  # MR Image Storage
    ds.SeriesInstanceUID = series_uid
    ds.SeriesDescription = description
    if instance is not None:
        ds.InstanceNumber = instance
    if time is not None:
        ds.AcquisitionTime = time
    ds.Rows, ds.Columns = rows, cols
    ds.PixelSpacing = [1.5, 2.0]
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 12, 11, 0
    ds.PixelData = np.full((rows, cols), value, dtype=np.uint16).tobytes()
    ds.save_as(path, enforce_file_format=True)


def test_order_is_instance_number_then_acquisition_time_then_name(tmp_path):
    uid = generate_uid()
    _write_frame(tmp_path / "a", instance=2, time="120000.0", series_uid=uid, value=3)
    _write_frame(tmp_path / "b", instance=1, time="120005.0", series_uid=uid, value=1)
    _write_frame(tmp_path / "c", instance=2, time="115959.0", series_uid=uid, value=2)
    _write_frame(tmp_path / "e", instance=3, time="120010.0", series_uid=uid, value=5)
    _write_frame(tmp_path / "d", instance=3, time="120010.0", series_uid=uid, value=4)
    scan = read_scan(tmp_path)
    assert scan.sources == ["b", "c", "a", "d", "e"]
    assert [int(f[0, 0]) for f in scan.frames] == [1, 2, 3, 4, 5]
    assert scan.pixel_spacing_mm == (1.5, 2.0)


def test_times_across_midnight_stay_increasing(tmp_path):
    uid = generate_uid()
    _write_frame(tmp_path / "1", instance=1, time="235959.5", series_uid=uid)
    _write_frame(tmp_path / "2", instance=2, time="000000.0", series_uid=uid)
    scan = read_scan(tmp_path)
    np.testing.assert_allclose(scan.frame_times_s, [0.0, 0.5])


# ---------------------------------------------------------------------------------- several series


def test_folder_with_two_series_is_listed_and_refused_unless_one_is_chosen(tmp_path):
    a, b = generate_uid(), generate_uid()
    for i in range(3):
        _write_frame(tmp_path / f"a{i}", instance=i + 1, time=None, series_uid=a, description="first")
    for i in range(2):
        _write_frame(tmp_path / f"b{i}", instance=i + 1, time=None, series_uid=b, rows=4, cols=6, description="second")
    infos = list_series(tmp_path)
    assert sorted((i.description, i.n_frames, i.cols, i.rows) for i in infos) == [("first", 3, 8, 8), ("second", 2, 6, 4)]
    with pytest.raises(ScanError, match="2 series") as refused:
        read_scan(tmp_path)
    assert "first" in str(refused.value) and "second" in str(refused.value)
    assert read_scan(tmp_path, series="second").n_frames == 2
    assert read_scan(tmp_path, series=b).shape == (4, 6)
    with pytest.raises(ScanError, match="no series matches"):
        read_scan(tmp_path, series="third")


# -------------------------------------------------------------------------------- multi-frame files


def _enhanced_mr(path, frames: np.ndarray, slope=2.0, intercept=-10.0):
    ds = _mr_dataset("1.2.840.10008.5.1.4.1.1.4.1")  # Enhanced MR Image Storage
    ds.SeriesInstanceUID = generate_uid()
    ds.NumberOfFrames = frames.shape[0]
    ds.Rows, ds.Columns = frames.shape[1:]
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 0
    measures = Dataset()
    measures.PixelSpacing = [0.8, 0.9]
    measures.SliceThickness = 6
    transform = Dataset()
    transform.RescaleSlope, transform.RescaleIntercept, transform.RescaleType = slope, intercept, "US"
    orientation = Dataset()
    orientation.ImageOrientationPatient = [1, 0, 0, 0, 0, -1]
    shared = Dataset()
    shared.PixelMeasuresSequence = Sequence([measures])
    shared.PixelValueTransformationSequence = Sequence([transform])
    shared.PlaneOrientationSequence = Sequence([orientation])
    ds.SharedFunctionalGroupsSequence = Sequence([shared])
    per_frame = []
    for i in range(frames.shape[0]):
        content = Dataset()
        content.FrameAcquisitionDateTime = f"20250101120000.{i * 25:02d}0000"
        position = Dataset()
        position.ImagePositionPatient = [0.0, float(i), 0.0]
        item = Dataset()
        item.FrameContentSequence = Sequence([content])
        item.PlanePositionSequence = Sequence([position])
        per_frame.append(item)
    ds.PerFrameFunctionalGroupsSequence = Sequence(per_frame)
    ds.PixelData = frames.astype(np.uint16).tobytes()
    ds.save_as(path, enforce_file_format=True)


def test_enhanced_mr_multiframe_file(tmp_path):
    frames = np.arange(3 * 5 * 4, dtype=np.uint16).reshape(3, 5, 4)
    _enhanced_mr(tmp_path / "enhanced.dcm", frames)
    scan = read_scan(tmp_path / "enhanced.dcm")
    assert scan.n_frames == 3 and scan.shape == (5, 4)
    assert scan.pixel_spacing_mm == (0.8, 0.9)
    np.testing.assert_allclose(scan.frames, frames * 2.0 - 10.0)
    np.testing.assert_array_equal(scan.raw, frames)
    np.testing.assert_allclose(scan.frame_times_s, [0.0, 0.25, 0.5])
    assert scan.sources == ["enhanced.dcm#0", "enhanced.dcm#1", "enhanced.dcm#2"]
    assert scan.geometry[2].position == (0.0, 2.0, 0.0)
    assert scan.header["slice_thickness_mm"] == 6.0
    # The same file alone in a folder is read as that one multi-frame scan.
    assert read_scan(tmp_path).n_frames == 3


def test_classic_multiframe_file_keeps_file_order():
    scan = read_scan(pydicom_file("SC_rgb_rle_2frame.dcm"))
    assert scan.n_frames == 2 and scan.shape == (100, 100)
    ds = pydicom.dcmread(pydicom_file("SC_rgb_rle_2frame.dcm"))
    expected = ds.pixel_array[1].astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
    np.testing.assert_allclose(scan.frames[1], expected, rtol=1e-5)


# ------------------------------------------------------------------------------------ compression

LOSSLESS = ["MR_small_jpeg_ls_lossless.dcm", "MR_small_jp2klossless.dcm", "MR_small_RLE.dcm"]


@pytest.mark.parametrize("name", LOSSLESS)
def test_lossless_compressed_files_decode_exactly(name):
    reference = read_scan(pydicom_file("MR_small.dcm"))
    scan = read_scan(pydicom_file(name))
    np.testing.assert_array_equal(scan.frames, reference.frames)
    assert scan.header["transfer_syntax"] != reference.header["transfer_syntax"]


@pytest.mark.parametrize(
    "name, syntax",
    [
        ("SC_rgb_jpeg_dcmtk.dcm", "1.2.840.10008.1.2.4.50"),  # JPEG baseline
        ("JPGExtended.dcm", "1.2.840.10008.1.2.4.51"),  # JPEG extended, 12 bit
        ("JPEGLSNearLossless_16.dcm", "1.2.840.10008.1.2.4.81"),  # JPEG-LS near-lossless
        ("JPEG2000.dcm", "1.2.840.10008.1.2.4.91"),  # JPEG 2000
    ],
)
def test_lossy_compressed_files_decode_to_the_uncompressed_reference(name, syntax):
    scan = read_scan(pydicom_file(name))
    assert scan.header["transfer_syntax"] == syntax
    ds = pydicom.dcmread(pydicom_file(name))
    assert scan.shape == (int(ds.Rows), int(ds.Columns))
    assert np.ptp(scan.frames) > 0
    if name == "JPEG2000.dcm":  # the same image as JPGExtended.dcm, both lossy: close, not equal
        other = read_scan(pydicom_file("JPGExtended.dcm")).frames
        assert np.abs(scan.frames - other).mean() < 0.05 * np.ptp(other)


# ---------------------------------------------------------------------------------------- PNG folder


def test_png_folder_natural_order_and_16_bit(tmp_path):
    for i in (10, 2, 1):
        cv2.imwrite(str(tmp_path / f"frame{i}.png"), np.full((6, 7), 1000 * i, np.uint16))
    scan = read_scan(tmp_path)
    assert scan.sources == ["frame1.png", "frame2.png", "frame10.png"]
    assert [float(f[0, 0]) for f in scan.frames] == [1000.0, 2000.0, 10000.0]
    assert scan.image_size == (7, 6)
    assert scan.header["warnings"]  # no manifest: spacing is only assumed, and says so
    assert natural_key("a10") > natural_key("a9")


def test_png_folder_of_different_sizes_names_the_file(tmp_path):
    cv2.imwrite(str(tmp_path / "0.png"), np.zeros((6, 7), np.uint8))
    cv2.imwrite(str(tmp_path / "1.png"), np.zeros((6, 8), np.uint8))
    with pytest.raises(ScanError, match=r"1\.png.*one size"):
        read_scan(tmp_path)


# ------------------------------------------------------------------------------------- refusals


def test_non_dicom_file_is_skipped_and_reported(kcl_series, tmp_path):
    shutil.copy(kcl_series / "IM_0011", tmp_path / "IM_0011")
    (tmp_path / "notes.txt").write_text("not an image")
    scan = read_scan(tmp_path)
    assert scan.n_frames == 1
    assert scan.skipped == [("notes.txt", "not a DICOM file")]


def test_truncated_file_names_the_file(tmp_path):
    with pytest.raises(ScanError, match="MR_truncated.dcm.*truncated"):
        read_scan(pydicom_file("MR_truncated.dcm"))
    shutil.copy(pydicom_file("MR_small.dcm"), tmp_path / "good.dcm")
    shutil.copy(pydicom_file("MR_truncated.dcm"), tmp_path / "bad.dcm")
    ds = pydicom.dcmread(tmp_path / "bad.dcm", stop_before_pixels=True)
    assert ds.SeriesInstanceUID == pydicom.dcmread(tmp_path / "good.dcm").SeriesInstanceUID
    with pytest.raises(ScanError, match="bad.dcm"):
        read_scan(tmp_path)
    kept = read_scan(tmp_path, skip_bad_frames=True)
    assert kept.n_frames == 1 and kept.lost[0][0] == "bad.dcm"


def test_missing_pixel_data_names_the_file():
    with pytest.raises(ScanError, match="rtplan.dcm: has no pixel data"):
        read_scan(pydicom_file("rtplan.dcm"))


def test_frames_of_different_sizes_name_the_file(tmp_path):
    uid = generate_uid()
    _write_frame(tmp_path / "f1", instance=1, time=None, series_uid=uid)
    _write_frame(tmp_path / "f2", instance=2, time=None, series_uid=uid, rows=9)
    with pytest.raises(ScanError, match="f2: frame is 8 x 9 but f1 is 8 x 8"):
        read_scan(tmp_path)


def test_empty_folder_and_missing_path(tmp_path):
    with pytest.raises(ScanError, match="folder is empty"):
        read_scan(tmp_path)
    with pytest.raises(ScanError, match="no such file"):
        read_scan(tmp_path / "nope")
    (tmp_path / "junk.bin").write_bytes(b"\x00" * 300)
    with pytest.raises(ScanError, match="no DICOM image files"):
        read_scan(tmp_path)


# ------------------------------------------------------------------------------------ in memory


def test_window_saturates_and_from_arrays():
    window = Window(center=100.0, width=50.0)
    np.testing.assert_array_equal(window.apply(np.array([0.0, 75.0, 100.0, 125.0, 1e6])), [0, 0, 128, 255, 255])
    scan = Scan.from_arrays(np.zeros((2, 3, 4)), pixel_spacing_mm=(0.5, 0.7), frame_interval_s=0.25)
    assert scan.image_size == (4, 3) and scan.frame_interval_s == 0.25
    assert scan.header["field_of_view_mm"] == [1.5, 2.8]
    with pytest.raises(ScanError, match="shape"):
        Scan.from_arrays(np.zeros((0, 3, 4)))
