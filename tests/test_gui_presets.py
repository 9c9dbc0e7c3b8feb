"""Presets with their templates, and the preset a scan gets (utmr.gui.presets), without Qt."""

from pathlib import Path

import numpy as np
import pytest

from utmr.errors import UtmrError
from utmr.gui.presets import (
    choose_preset,
    misfit,
    save_preset_with_templates,
    seed_problem,
    shipped_frame,
    store_template,
    template_size,
    templates_folder,
)
from utmr.pipeline.markers import load_template
from utmr.pipeline.params import Params, load_preset
from utmr.resources import preset_path


def test_template_size_is_odd_and_within_the_schema_limits():
    assert template_size(10, 10, 19, 14) == 9
    assert template_size(10, 10, 20, 12) == 11  # 10 px box -> 11 (odd)
    assert template_size(5, 5, 5.5, 5.2) == 3
    assert template_size(0, 0, 300, 40) == 101


def test_saved_preset_carries_its_templates_and_reloads_equal(tmp_path):
    dark = np.full((9, 9), 200, np.uint8)
    dark[3:6, 3:6] = 20
    ref = store_template(dark, (40.0, 50.0), 9)
    params = Params.defaults().replace({"templates.templates": (ref,), "edges.low_threshold": 20.0})
    path = tmp_path / "presets" / "mine.json"
    path.parent.mkdir()
    saved = save_preset_with_templates(params, path)
    copy = templates_folder(path) / "templates_1.png"
    assert saved.get("templates.templates")[0].path == str(copy.resolve())
    assert np.array_equal(load_template(copy), dark)
    assert '"path": "mine_templates/templates_1.png"' in path.read_text()
    assert load_preset(path) == saved
    assert saved.get("templates.templates")[0].center == (40.0, 50.0)


def test_saving_again_keeps_templates_already_beside_the_preset(tmp_path):
    refs = tuple(store_template(np.full((5, 5), v, np.uint8), (5.0, 5.0), 5) for v in (10, 90))
    path = tmp_path / "p.json"
    first = save_preset_with_templates(Params.defaults().replace({"templates.templates": refs}), path)
    dropped = first.replace({"templates.templates": first.get("templates.templates")[1:]})
    second = save_preset_with_templates(dropped, path, force=True)
    only = second.get("templates.templates")
    assert len(only) == 1
    assert load_template(only[0].path)[0, 0] == 90


def test_refuses_to_replace_a_preset_without_force(tmp_path):
    path = tmp_path / "p.json"
    save_preset_with_templates(Params.defaults(), path)
    with pytest.raises(UtmrError, match="already exists"):
        save_preset_with_templates(Params.defaults(), path)


PHANTOM_SHAPE = (192, 132)  # rows, cols: the built-in phantom's frame
KCL_SHAPE = (320, 320)


def _shipped(name):
    return load_preset(preset_path(name)), preset_path(name), name


def test_a_seed_outside_the_frame_is_named_and_an_automatic_one_fits_anywhere():
    seeded = Params.defaults().replace({"mask.seed": (160.0, 230.0)})
    assert seed_problem(seeded, PHANTOM_SHAPE) == "the flood-fill seed (160, 230) lies outside the 132 x 192 frame"
    assert seed_problem(seeded, KCL_SHAPE) is None
    assert seed_problem(Params.defaults(), (8, 8)) is None  # automatic seed
    assert seed_problem(seeded.replace({"mask.enabled": False}), PHANTOM_SHAPE) is None  # no fill, no seed


def test_a_shipped_preset_fits_only_frames_of_the_size_it_was_made_for(tmp_path):
    phantom, kcl = _shipped("phantom"), _shipped("kcl")
    assert shipped_frame(preset_path("kcl")) == KCL_SHAPE and shipped_frame(tmp_path / "kcl.json") is None
    assert misfit(*phantom[:2], KCL_SHAPE) == "it was made for 132 x 192 frames, not 320 x 320"
    assert misfit(*phantom[:2], PHANTOM_SHAPE) is None and misfit(*kcl[:2], KCL_SHAPE) is None
    assert "outside the 132 x 192 frame" in misfit(*kcl[:2], PHANTOM_SHAPE)
    mine = tmp_path / "kcl.json"  # a copy of its own, not the shipped file: only the seed counts
    assert misfit(kcl[0], mine, (256, 256)) is None


def test_without_a_preset_each_scan_gets_the_shipped_one_made_for_it():
    for shape, name in ((KCL_SHAPE, "kcl"), (PHANTOM_SHAPE, "phantom")):
        choice = choose_preset(shape, None)
        assert (choice.name, choice.path, choice.kept) == (name, preset_path(name), False)
        assert choice.params == load_preset(preset_path(name))
        assert choice.why == f"chose the shipped preset {name}, made for {shape[1]} x {shape[0]} frames"


def test_the_current_preset_is_kept_only_if_it_fits():
    kcl = _shipped("kcl")
    assert choose_preset(KCL_SHAPE, kcl).kept
    choice = choose_preset(PHANTOM_SHAPE, kcl)  # kcl's seed (160, 230) is outside the phantom
    assert choice.name == "phantom" and not choice.kept
    assert choice.why.startswith("the parameters kcl do not fit (the flood-fill seed (160, 230) lies outside")
    mine = (Params.defaults().replace({"edges.low_threshold": 12.0}), Path("/data/mine.json"), "mine")
    kept = choose_preset(PHANTOM_SHAPE, mine)
    assert kept.kept and kept.params is mine[0] and kept.why == "kept the parameters mine: they fit the 132 x 192 frame"


def test_a_scan_no_shipped_preset_fits_gets_the_defaults():
    choice = choose_preset((256, 256), _shipped("kcl"))
    assert (choice.name, choice.path, choice.params) == ("defaults", None, Params.defaults())
    assert choice.why.endswith("no shipped preset is made for 256 x 256 frames: the schema defaults")
    assert "made for 320 x 320 frames, not 256 x 256" in choice.why
