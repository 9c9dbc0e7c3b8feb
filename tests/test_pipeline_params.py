"""Params, presets (load/save/refusals) and --set overrides."""

import json
from pathlib import Path

import numpy as np
import pytest

from utmr.errors import UtmrError
from utmr.pipeline.markers import save_template
from utmr.pipeline.params import (
    Params,
    PresetError,
    apply_overrides,
    load_preset,
    parse_override,
    preset_text,
    save_preset,
)
from utmr.pipeline.schema import SCHEMA, MorphOp, TemplateRef
from utmr.resources import PRESETS_DIR


def _write(path: Path, doc) -> Path:
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def _doc() -> dict:
    return Params.defaults().to_document()


def test_defaults_hold_every_parameter():
    p = Params.defaults()
    for stage in SCHEMA:
        assert set(p[stage.name]) == {"enabled", *stage.names}
        assert p.enabled(stage.name) == stage.default_enabled
    assert p.get("edges.low_threshold") == 30.0
    assert p.get("second_pass.enabled") is False


def test_replace_is_validated_and_leaves_the_original_alone():
    p = Params.defaults()
    q = p.replace({"edges.low_threshold": 50, "mask.seed": [10, 20]}, risk={"enabled": False})
    assert q.get("edges.low_threshold") == 50.0 and q.get("mask.seed") == (10.0, 20.0)
    assert not q.enabled("risk")
    assert p.get("edges.low_threshold") == 30.0 and p.enabled("risk")
    assert q.diff(p) == ["edges.low_threshold", "mask.seed", "risk.enabled"]
    assert p == Params.defaults() and hash(p) == hash(Params.defaults()) and q != p
    with pytest.raises(PresetError, match="edges.low_threshold: 1200 is above the maximum 1000"):
        p.replace({"edges.low_threshold": 1200})
    with pytest.raises(PresetError, match="unknown parameter 'edges.nope'"):
        p.replace({"edges.nope": 1})
    with pytest.raises(PresetError, match="risk: danger_mm 5 must be below medium_mm 2.5"):
        p.replace({"risk.danger_mm": 5.0})
    with pytest.raises(PresetError, match="risk: medium_mm 4 must be below safe_mm 4"):
        p.replace({"risk.medium_mm": 4.0})
    with pytest.raises(TypeError):
        p["edges"]["low_threshold"] = 1


def test_stage_key_changes_only_for_the_changed_stage():
    p = Params.defaults()
    q = p.replace({"risk.safe_mm": 6.0})
    assert q.stage_key("risk") != p.stage_key("risk")
    assert all(q.stage_key(s.name) == p.stage_key(s.name) for s in SCHEMA if s.name != "risk")


def test_save_load_round_trip_is_exact(tmp_path):
    (tmp_path / "templates").mkdir()
    tpl = tmp_path / "templates" / "m0.png"
    save_template(tpl, np.arange(49, dtype=np.uint8).reshape(7, 7))
    p = Params.defaults().replace({
        "templates.templates": [{"path": str(tpl), "center": [12.5, 30.0], "size": 7}],
        "morphology.ops": [MorphOp("close", 5, "ellipse"), MorphOp("dilate", 3, "cross")],
        "filter.sigma_x": 1.3, "slicing.boost_range": [120, 200], "mask.seed": [100.25, 50.0],
    })
    path = save_preset(p, tmp_path / "a.json", name="test", description="round trip")
    doc = json.loads(path.read_text())
    assert doc["format"] == "utmr.preset" and doc["version"] == 1
    assert doc["stages"]["templates"]["templates"][0]["path"] == "templates/m0.png"
    loaded = load_preset(path)
    assert loaded == p
    assert loaded.get("templates.templates")[0] == TemplateRef(str(tpl.resolve()), (12.5, 30.0), 7)
    again = tmp_path / "b.json"
    save_preset(loaded, again, name="test", description="round trip")
    assert again.read_bytes() == path.read_bytes()
    with pytest.raises(UtmrError, match="already exists"):
        save_preset(p, path)
    save_preset(p.replace({"filter.sigma_x": 2.0}), path, force=True)
    assert load_preset(path).get("filter.sigma_x") == 2.0
    sub = tmp_path / "elsewhere" / "c.json"
    sub.parent.mkdir()
    save_preset(loaded, sub)
    assert json.loads(sub.read_text())["stages"]["templates"]["templates"][0]["path"] == "../templates/m0.png"
    assert load_preset(sub) == p


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d["stages"]["edges"].__setitem__("low_threshold", 1200),
         "stages.edges.low_threshold: 1200 is above the maximum 1000"),
        (lambda d: d["stages"]["edges"].__setitem__("surprise", 1), "stages.edges.surprise: unknown parameter"),
        (lambda d: d["stages"]["edges"].pop("aperture"), "stages.edges.aperture: missing"),
        (lambda d: d["stages"]["edges"].pop("enabled"), "stages.edges.enabled: missing"),
        (lambda d: d["stages"].pop("risk"), "stages.risk: missing"),
        (lambda d: d["stages"].__setitem__("colour", {}), "stages.colour: unknown stage"),
        (lambda d: d.__setitem__("extra", 1), "extra: unknown key"),
        (lambda d: d.__setitem__("version", 2), "version: 2 is not a known version"),
        (lambda d: d.__setitem__("format", "utmr.points"), "format: 'utmr.points' is not 'utmr.preset'"),
        (lambda d: d.pop("stages"), "stages: missing"),
        (lambda d: d["stages"]["slicing"].__setitem__("offset", "5"), "stages.slicing.offset: '5' is not an integer"),
        (lambda d: d["stages"]["edges"].__setitem__("high_threshold", 10.0),
         "stages.edges: low_threshold 30 must not exceed high_threshold 10"),
        (lambda d: d["stages"]["blobs"].__setitem__("max_inertia", 0.2),
         "stages.blobs: min_inertia 0.3 must not exceed max_inertia 0.2"),
        (lambda d: d["stages"]["blobs"].__setitem__("max_convexity", 1.5),
         "stages.blobs.max_convexity: 1.5 is above the maximum 1"),
        (lambda d: d["stages"]["templates"].__setitem__("templates", [{"path": "missing.png", "center": None,
                                                                         "size": 7}]),
         "stages.templates.templates\\[0\\].path: .*missing.png: cannot read template"),
    ],
)
def test_load_refuses_bad_presets_naming_file_and_field(tmp_path, change, message):
    doc = _doc()
    change(doc)
    path = _write(tmp_path / "kcl.json", doc)
    with pytest.raises(PresetError, match=f"kcl.json: {message}"):
        load_preset(path)


def test_parameters_added_later_may_be_left_out_and_are_written_only_when_set(tmp_path):
    doc = _doc()
    assert "max_circularity" not in doc["stages"]["blobs"], "left out while at the default"
    assert "min_circularity" in doc["stages"]["blobs"]
    loaded = load_preset(_write(tmp_path / "old.json", doc))
    assert loaded == Params.defaults()
    assert (loaded.get("blobs.max_circularity"), loaded.get("blobs.max_convexity"), loaded.get("blobs.max_inertia")) == \
        (1.0, 1.0, 1.0)
    changed = loaded.replace({"blobs.max_inertia": 0.8})
    saved = save_preset(changed, tmp_path / "new.json")
    assert json.loads(saved.read_text())["stages"]["blobs"]["max_inertia"] == 0.8
    assert load_preset(saved) == changed
    doc["stages"]["blobs"]["max_inertia"] = 0.9
    assert load_preset(_write(tmp_path / "given.json", doc)).get("blobs.max_inertia") == 0.9


def test_load_refuses_a_template_of_another_size(tmp_path):
    save_template(tmp_path / "t.png", np.zeros((9, 9), np.uint8))
    doc = _doc()
    doc["stages"]["templates"]["templates"] = [{"path": "t.png", "center": None, "size": 7}]
    with pytest.raises(PresetError, match="p.json: stages.templates.templates\\[0\\].size: 7 but .*t.png is 9 x 9 px"):
        load_preset(_write(tmp_path / "p.json", doc))


def test_load_refuses_non_json_and_missing_files(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(PresetError, match="bad.json: not valid JSON"):
        load_preset(bad)
    nan = tmp_path / "nan.json"
    nan.write_text(json.dumps(_doc()).replace('"sigma_x": 1.0', '"sigma_x": NaN'), encoding="utf-8")
    with pytest.raises(PresetError, match="nan.json: not valid JSON: NaN is not allowed"):
        load_preset(nan)
    with pytest.raises(PresetError, match="nothere.json: cannot read"):
        load_preset(tmp_path / "nothere.json")


def test_preset_text_is_what_save_writes(tmp_path):
    p = Params.defaults()
    path = save_preset(p, tmp_path / "d.json")
    assert path.read_text(encoding="utf-8") == preset_text(p, path)


@pytest.mark.parametrize(
    "text, path, value",
    [
        ("edges.low_threshold=45", "edges.low_threshold", 45.0),
        ("edges.aperture=5", "edges.aperture", 5),
        ("edges.l2_gradient=true", "edges.l2_gradient", True),
        ("risk.enabled=off", "risk.enabled", False),
        ("slicing.boost_range=100,200", "slicing.boost_range", (100, 200)),
        ("mask.seed=12.5, 40", "mask.seed", (12.5, 40.0)),
        ("mask.seed=auto", "mask.seed", None),
        ("walls.method=exact", "walls.method", "exact"),
        ('morphology.ops=[{"op": "open", "size": 3, "shape": "rect"}]', "morphology.ops",
         (MorphOp("open", 3, "rect"),)),
    ],
)
def test_parse_override(text, path, value):
    assert parse_override(text) == (path, value)


@pytest.mark.parametrize(
    "text, message",
    [
        ("edges.low_threshold", "expected stage.name=value"),
        ("edges.low=3", "unknown parameter 'edges.low'"),
        ("edges.low_threshold=abc", "'abc' is not a number"),
        ("edges.low_threshold=2000", "2000 is above the maximum 1000"),
        ("edges.aperture=4", "'4' is not one of 3, 5, 7"),
        ("edges.l2_gradient=maybe", "'maybe' is not true or false"),
    ],
)
def test_parse_override_refusals_name_the_override(text, message):
    with pytest.raises(PresetError, match=f"--set '{text}': {message}"):
        parse_override(text)


def test_apply_overrides_in_order_and_cross_checks():
    p = apply_overrides(Params.defaults(), ["edges.low_threshold=10", "edges.low_threshold=20", "risk.safe_mm=9"])
    assert p.get("edges.low_threshold") == 20.0 and p.get("risk.safe_mm") == 9.0
    with pytest.raises(PresetError, match="--set: edges: low_threshold 95 must not exceed high_threshold 90"):
        apply_overrides(Params.defaults(), ["edges.low_threshold=95"])


@pytest.mark.parametrize("name", ["phantom", "kcl"])
def test_shipped_presets_load_and_round_trip(name, tmp_path):
    path = PRESETS_DIR / f"{name}.json"
    p = load_preset(path)
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert preset_text(p, path, name=doc.get("name"), description=doc.get("description")) == \
        path.read_text(encoding="utf-8")
