"""Presets with their templates (utmr.gui.presets), without Qt."""

import numpy as np
import pytest

from utmr.errors import UtmrError
from utmr.gui.presets import save_preset_with_templates, store_template, template_size, templates_folder
from utmr.pipeline.markers import load_template
from utmr.pipeline.params import Params, load_preset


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
