"""``utmr header``: the table for people and the JSON for scripts, on the real series."""

from __future__ import annotations

import json

import pytest

from utmr.cli import main


def test_header_json_on_the_real_series(kcl_series, capsys):
    assert main(["header", str(kcl_series), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["manufacturer"] == "Philips Medical Systems"
    assert doc["model"] == "Achieva"
    assert doc["series_description"] == "TSE_Wire_Vis"
    assert doc["sequence"].startswith("SE")
    assert doc["flip_angle_deg"] == 45.0
    assert doc["pixel_spacing_mm"] == [0.9375, 0.9375]
    assert doc["matrix"] == [320, 320]
    assert doc["field_of_view_mm"] == [300.0, 300.0]
    assert doc["n_frames"] == 100
    assert doc["frame_interval_s"] == pytest.approx(0.53, abs=0.02)
    assert doc["bits_stored"] == 12


def test_header_table_on_the_real_series(kcl_series, capsys):
    assert main(["header", str(kcl_series)]) == 0
    out = capsys.readouterr().out
    assert "Field strength" in out and "3 T" in out
    assert "TR" in out and "536 ms" in out
    assert "Frame interval" in out and "0.54 s" in out
