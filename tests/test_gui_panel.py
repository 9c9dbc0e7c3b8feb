"""The parameter panel (utmr.gui.parameter_panel): generated from the schema, edits validated."""

from dataclasses import replace

import numpy as np
import pytest
from PyQt5.QtCore import QEvent, QPoint, QPointF, Qt
from PyQt5.QtGui import QMouseEvent
from PyQt5.QtWidgets import QApplication, QCheckBox, QComboBox

from utmr.gui.parameter_panel import EDITORS, ParameterPanel, decimals_for, held_in_order
from utmr.gui.presets import store_template
from utmr.pipeline.params import Params
from utmr.pipeline.schema import KINDS, SCHEMA, MorphOp, Param


@pytest.fixture
def panel(qtbot):
    widget = ParameterPanel(Params.defaults())
    qtbot.addWidget(widget)
    edits = []
    widget.params_edited.connect(edits.append)
    widget.edits = edits
    return widget


def test_every_schema_parameter_and_switch_has_a_widget(panel):
    for stage in SCHEMA:
        if stage.can_disable:
            assert isinstance(panel.widget_for(f"{stage.name}.enabled"), QCheckBox)
        for param in stage.params:
            widget = panel.widget_for(param.path)
            assert widget.objectName() == f"param_{stage.name}_{param.name}"
            assert param.help in widget.toolTip()
    assert set(EDITORS) == set(KINDS)


def test_a_parameter_added_to_the_schema_appears_without_gui_changes(qtbot, monkeypatch):
    from utmr.pipeline import params as params_module
    from utmr.pipeline import schema as schema_module

    extra = Param("edges", "new_knob", "float", 0.5, 0.0, 1.0, 0.05, help="added later")
    schema = tuple(replace(s, params=s.params + (extra,)) if s.name == "edges" else s for s in SCHEMA)
    monkeypatch.setattr(schema_module, "SCHEMA", schema)
    monkeypatch.setattr(schema_module, "_STAGES", {s.name: s for s in schema})
    monkeypatch.setattr(params_module, "SCHEMA", schema)
    widget = ParameterPanel(params_module.Params.defaults())
    qtbot.addWidget(widget)
    edits = []
    widget.params_edited.connect(edits.append)
    assert widget.editors["edges.new_knob"].value() == 0.5
    widget.editors["edges.new_knob"].slider.setValue(0.75)
    assert edits[-1].get("edges.new_knob") == 0.75


def test_widgets_show_the_params(panel):
    params = Params.defaults().replace({"edges.low_threshold": 12.0, "mask.connectivity": 8,
                                        "blobs.threshold_range": (20, 150), "second_pass.enabled": True})
    panel.set_params(params)
    assert panel.editors["edges.low_threshold"].value() == 12.0
    assert panel.widget_for("mask.connectivity").currentText() == "8"
    assert panel.editors["blobs.threshold_range"].value() == (20, 150)
    assert panel.widget_for("second_pass.enabled").isChecked()
    assert panel.edits == []  # showing is not editing


def test_moving_a_slider_emits_validated_params(panel):
    slider = panel.editors["filter.sigma_x"].slider
    slider.setValue(2.5)
    assert panel.edits[-1].get("filter.sigma_x") == 2.5
    panel.editors["blobs.threshold_range"].slider.setValue((30, 120))
    assert panel.edits[-1].get("blobs.threshold_range") == (30, 120)
    combo = panel.widget_for("walls.method")
    assert isinstance(combo, QComboBox)
    combo.setCurrentText("exact")
    assert panel.edits[-1].get("walls.method") == "exact"


def test_stage_switch_from_the_keyboard(panel, qtbot):
    box = panel.widget_for("edges.enabled")
    box.setFocus()
    qtbot.keyClick(box, Qt.Key_Space)
    assert panel.edits[-1].enabled("edges") is False
    assert not panel.groups["edges"].content.isEnabled()


def test_a_value_pushed_past_its_partner_stops_at_it(panel):
    slider = panel.editors["edges.low_threshold"].slider
    slider.setValue(500.0)  # above the high threshold 90: held at it, not refused
    assert panel.edits[-1].get("edges.low_threshold") == 90.0
    assert panel.editors["edges.low_threshold"].value() == 90.0
    label = panel.groups["edges"].error_label
    assert "low_threshold stops at 90" in label.text() and "#d04040" not in label.styleSheet()
    slider.setValue(40.0)
    assert panel.edits[-1].get("edges.low_threshold") == 40.0
    assert label.text() == "" and label.isHidden()


def test_a_refused_edit_names_the_value_kept(panel, monkeypatch):
    from utmr.gui import parameter_panel

    monkeypatch.setattr(parameter_panel, "held_in_order", lambda stage, name, value, values: (value, None))
    panel.editors["edges.low_threshold"].slider.setValue(500.0)  # nothing holds it: refused
    assert panel.edits == [] and panel.editors["edges.low_threshold"].value() == 30.0
    text = panel.groups["edges"].error_label.text()
    assert "must not exceed" in text and text.endswith("low_threshold stays 30")


def test_held_in_order_keeps_strict_groups_a_step_apart():
    stage = next(s for s in SCHEMA if s.strict_order and s.ordered)
    low, high = stage.ordered[0][:2]
    values = Params.defaults()[stage.name]
    step = next(p for p in stage.params if p.name == high).step
    value, note = held_in_order(stage, high, values[low] - 5, values)
    assert value == pytest.approx(values[low] + step) and note.startswith(f"{high} stops at")
    assert held_in_order(stage, high, values[high], values) == (values[high], None)


def drag(qtbot, slider, to_x, steps=12):
    """Press on the slider's handle, move to ``to_x`` (widget px) in steps, release: a real drag."""
    groove = slider.rect()
    span = (slider.value() - slider.minimum()) / (slider.maximum() - slider.minimum())
    start = QPoint(int(groove.left() + 8 + span * (groove.width() - 16)), groove.center().y())
    qtbot.mousePress(slider, Qt.LeftButton, pos=start)
    for i in range(1, steps + 1):  # QTest's mouseMove carries no button: send the moves
        at = QPoint(start.x() + (to_x - start.x()) * i // steps, start.y())
        QApplication.sendEvent(slider, QMouseEvent(QEvent.MouseMove, QPointF(at), Qt.NoButton, Qt.LeftButton,
                                                   Qt.NoModifier))
    qtbot.mouseRelease(slider, Qt.LeftButton, pos=QPoint(to_x, start.y()))


def test_dragging_the_low_threshold_past_the_high_one_holds_it_there(panel, qtbot, screenshot_dir):
    panel.resize(420, 900)
    panel.show()
    panel.expand("edges")
    qtbot.waitExposed(panel)
    editor = panel.editors["edges.low_threshold"]
    inner = editor.slider._slider
    drag(qtbot, inner, inner.width() - 4)  # far past the high threshold 90
    label = panel.groups["edges"].error_label
    assert editor.value() == 90.0 and panel.params.get("edges.low_threshold") == 90.0
    assert "stops at 90" in label.text() and "#d04040" not in label.styleSheet()
    assert "must not exceed" not in label.text()
    panel.grab().save(str(screenshot_dir / "panel_drag_held.png"))
    drag(qtbot, inner, inner.width() // 20)  # back below it: a valid value, the note goes
    assert editor.value() < 90.0 and panel.params.get("edges.low_threshold") == editor.value()
    assert label.isHidden() and label.text() == ""


def test_point_editor_shows_the_seed_and_goes_back_to_auto(panel):
    assert panel.set_value("mask.seed", (12.5, 40.0))
    editor = panel.editors["mask.seed"]
    assert "x 12.5, y 40.0" in editor.label.text()
    editor.auto_button.click()
    assert panel.edits[-1].get("mask.seed") is None
    assert editor.label.text() == "auto"


def test_morphology_list_add_edit_move_remove(panel):
    editor = panel.editors["morphology.ops"]
    editor.add_button.click()
    assert panel.edits[-1].get("morphology.ops") == (MorphOp("close", 3, "ellipse"),) * 2
    editor.table.cellWidget(1, 0).setCurrentText("dilate")
    editor.table.cellWidget(1, 1).setValue(5)
    ops = panel.edits[-1].get("morphology.ops")
    assert ops == (MorphOp("close", 3, "ellipse"), MorphOp("dilate", 5, "ellipse"))
    editor.table.selectRow(1)
    editor.up_button.click()
    assert panel.edits[-1].get("morphology.ops")[0] == MorphOp("dilate", 5, "ellipse")
    editor.table.selectRow(0)
    editor.remove_button.click()
    assert panel.edits[-1].get("morphology.ops") == (MorphOp("close", 3, "ellipse"),)


def test_templates_show_as_thumbnails_and_can_be_deleted(panel):
    refs = tuple(store_template(np.full((7, 7), v, np.uint8), (10.0, 10.0), 7) for v in (30, 200))
    assert panel.set_value("templates.templates", refs)
    editor = panel.editors["templates.templates"]
    assert len(editor.thumbnails) == 2
    assert editor.thumbnails[0].pixmap() is not None and not editor.thumbnails[0].pixmap().isNull()
    assert "2 of 4" in editor.hint.text()
    editor.delete_buttons[0].click()
    assert panel.edits[-1].get("templates.templates") == (refs[1],)


def test_decimals_follow_the_step():
    assert [decimals_for(s) for s in (None, 1.0, 0.5, 0.1, 0.05, 0.01)] == [0, 0, 1, 1, 2, 2]
