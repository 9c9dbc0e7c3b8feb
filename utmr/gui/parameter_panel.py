"""The parameter panel, generated from the schema (:data:`utmr.pipeline.schema.SCHEMA`, read when
the panel is built).

One collapsible group per stage, with its on/off box, and one editor per parameter chosen by
the parameter's *kind* (:data:`EDITORS`): sliders with numeric fields for numbers, superqt range
sliders for ``(lo, hi)`` pairs, a check box for flags, a list for choices, the seed's position,
an editor for the morphology list and thumbnails of the templates. Nothing here names a
parameter: a parameter added to the schema appears without changes to this module.

The panel holds no parameters of its own: :meth:`ParameterPanel.set_params` shows a
:class:`~utmr.pipeline.params.Params` and every edit emits ``params_edited(new_params)``, made
with :meth:`Params.replace` (so validated). A value pushed past a parameter it must not pass
(a stage's ``ordered`` groups, e.g. the low threshold past the high one) stops at it
(:func:`held_in_order`), with a note under the stage; an edit the schema still refuses is undone
in the widget and the reason, with the value kept, shown under the stage.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

from PyQt5.QtCore import QSize, Qt, pyqtSignal
from PyQt5.QtGui import QImage, QPixmap
from PyQt5.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFormLayout,
    QFrame,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QSpinBox,
    QTableWidget,
    QToolButton,
    QVBoxLayout,
    QWidget,
)
from superqt import QLabeledDoubleRangeSlider, QLabeledDoubleSlider, QLabeledRangeSlider, QLabeledSlider

from utmr.errors import UtmrError
from utmr.pipeline.markers import load_template
from utmr.pipeline.params import Params, PresetError
from utmr.pipeline import schema as schema_module
from utmr.pipeline.schema import (
    MORPH_OPERATIONS,
    MORPH_SHAPES,
    MORPH_SIZE_LIMITS,
    MorphOp,
    Param,
    Stage,
    TemplateRef,
)

THUMBNAIL_PX = 56


def decimals_for(step: float | None) -> int:
    """Decimals to show for a slider moving in ``step`` (0.05 -> 2, 0.1 -> 1, 1 -> 0)."""
    if not step or step >= 1:
        return 0
    return min(6, max(0, int(math.ceil(-math.log10(step) - 1e-9))))


def held_in_order(stage: Stage, name: str, value: Any, values: Mapping[str, Any]) -> tuple[Any, str | None]:
    """``value`` for parameter ``name`` of ``stage`` held between its neighbours in the stage's
    ``ordered`` groups (a step away with ``strict_order``), given the stage's other ``values``;
    returns ``(value, note)``, the note saying where it stopped (None if it did not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value, None
    param = next(p for p in stage.params if p.name == name)
    gap = (param.step or 0) if stage.strict_order else 0
    for names in stage.ordered:
        if name not in names:
            continue
        i = names.index(name)
        if i > 0 and value < values[names[i - 1]] + gap:
            return _held(param, values[names[i - 1]] + gap, names[i - 1], values[names[i - 1]])
        if i + 1 < len(names) and value > values[names[i + 1]] - gap:
            return _held(param, values[names[i + 1]] - gap, names[i + 1], values[names[i + 1]])
    return value, None


def _held(param: Param, value: float, neighbour: str, neighbour_value: Any) -> tuple[Any, str]:
    """``(value, note)`` for ``param`` stopped at ``value`` by ``neighbour``."""
    value = int(round(value)) if param.kind == "int" else round(float(value), 9)
    return value, f"{param.name} stops at {_num(value)}: {neighbour} is {_num(neighbour_value)}"


def _num(value: Any) -> str:
    """``154`` for 154.0, else the value as written."""
    return str(int(value)) if isinstance(value, float) and value.is_integer() else str(value)


def _limits(param: Param) -> tuple[float, float]:
    """Slider limits: the parameter's own, or a wide default where the schema gives none."""
    lo = -1e6 if param.minimum is None else float(param.minimum)
    hi = 1e6 if param.maximum is None else float(param.maximum)
    return lo, hi


class Editor:
    """One parameter's widget: ``widget``, :meth:`value`, :meth:`set_value` (without emitting)
    and ``on_change`` called with the new value when the user edits it."""

    def __init__(self, param: Param, on_change: Callable[[Any], None]):
        self.param = param
        self.on_change = on_change
        self.widget: QWidget = self.build()
        self.widget.setToolTip(f"{param.path}: {param.help}" + (f" ({param.unit})" if param.unit else ""))
        self.widget.setObjectName(f"param_{param.stage}_{param.name}")

    def build(self) -> QWidget:
        raise NotImplementedError

    def value(self) -> Any:
        raise NotImplementedError

    def set_value(self, value: Any) -> None:
        raise NotImplementedError

    def _emit(self, *_args) -> None:
        self.on_change(self.value())


class _Blocked:
    def __init__(self, *widgets: QWidget):
        self._widgets = widgets

    def __enter__(self):
        self._old = [w.blockSignals(True) for w in self._widgets]

    def __exit__(self, *exc):
        for w, old in zip(self._widgets, self._old):
            w.blockSignals(old)


class FloatEditor(Editor):
    """A slider with a numeric field, in the parameter's steps."""

    def build(self) -> QWidget:
        p = self.param
        slider = QLabeledDoubleSlider(Qt.Horizontal)
        lo, hi = _limits(p)
        self.decimals = decimals_for(p.step) if p.step else 3
        slider.setDecimals(self.decimals)
        slider.setRange(lo, hi)
        slider.setSingleStep(float(p.step or (hi - lo) / 100.0))
        slider.valueChanged.connect(self._emit)
        self.slider = slider
        return slider

    def value(self) -> float:
        return round(float(self.slider.value()), self.decimals)

    def set_value(self, value: float) -> None:
        with _Blocked(self.slider):
            self.slider.setValue(float(value))


class IntEditor(Editor):
    """An integer slider with a numeric field."""

    def build(self) -> QWidget:
        p = self.param
        slider = QLabeledSlider(Qt.Horizontal)
        lo, hi = _limits(p)
        slider.setRange(int(lo), int(hi))
        slider.setSingleStep(int(p.step or 1))
        slider.setPageStep(max(int(p.step or 1) * 10, 1))
        slider.valueChanged.connect(self._emit)
        self.slider = slider
        return slider

    def value(self) -> int:
        return int(self.slider.value())

    def set_value(self, value: int) -> None:
        with _Blocked(self.slider):
            self.slider.setValue(int(value))


class BoolEditor(Editor):
    def build(self) -> QWidget:
        self.box = QCheckBox()
        self.box.toggled.connect(self._emit)
        return self.box

    def value(self) -> bool:
        return self.box.isChecked()

    def set_value(self, value: bool) -> None:
        with _Blocked(self.box):
            self.box.setChecked(bool(value))


class ChoiceEditor(Editor):
    def build(self) -> QWidget:
        self.combo = QComboBox()
        for choice in self.param.choices or ():
            self.combo.addItem(str(choice))
        self.combo.currentIndexChanged.connect(self._emit)
        return self.combo

    def value(self) -> Any:
        return self.param.choices[self.combo.currentIndex()]

    def set_value(self, value: Any) -> None:
        with _Blocked(self.combo):
            self.combo.setCurrentIndex(list(self.param.choices).index(value))


class RangeEditor(Editor):
    """A two-handle superqt slider for a ``(lo, hi)`` pair, with both values editable."""

    def build(self) -> QWidget:
        p = self.param
        slider = QLabeledRangeSlider(Qt.Horizontal) if p.integer else QLabeledDoubleRangeSlider(Qt.Horizontal)
        if not p.integer:
            slider.setDecimals(decimals_for(p.step))
        slider.setRange(*_limits(p))
        slider.setSingleStep(p.step or 1)
        slider.setHandleLabelPosition(QLabeledRangeSlider.LabelPosition.NoLabel)
        slider.setEdgeLabelMode(QLabeledRangeSlider.EdgeLabelMode.LabelIsValue)
        slider.valueChanged.connect(self._emit)
        self.slider = slider
        return slider

    def value(self) -> tuple:
        lo, hi = self.slider.value()
        if self.param.integer:
            return int(round(lo)), int(round(hi))
        digits = decimals_for(self.param.step)
        return round(float(lo), digits), round(float(hi), digits)

    def set_value(self, value: tuple) -> None:
        with _Blocked(self.slider):
            self.slider.setValue(tuple(value))


class PointEditor(Editor):
    """A point ``(x, y)`` or automatic: shows it, and a button goes back to automatic. The
    player sets it by a click on the image (:meth:`ParameterPanel.set_value`)."""

    def build(self) -> QWidget:
        box = QWidget()
        layout = QHBoxLayout(box)
        layout.setContentsMargins(0, 0, 0, 0)
        self.label = QLabel()
        self.auto_button = QPushButton("Auto")
        self.auto_button.setToolTip("Forget the position: automatic (A on the player)")
        self.auto_button.clicked.connect(lambda: self.on_change(None))
        layout.addWidget(self.label, 1)
        layout.addWidget(self.auto_button)
        self._value = None
        return box

    def value(self) -> tuple | None:
        return self._value

    def set_value(self, value: tuple | None) -> None:
        self._value = None if value is None else (float(value[0]), float(value[1]))
        self.label.setText("auto" if value is None else f"x {value[0]:.1f}, y {value[1]:.1f}")
        self.label.setToolTip("Automatic: click the image to set it" if value is None else "Click the image to move it")
        self.auto_button.setEnabled(value is not None)


class MorphOpsEditor(Editor):
    """An ordered list of morphology operations: operation, kernel size (px), shape; rows can be
    added, removed and moved."""

    def build(self) -> QWidget:
        box = QWidget()
        layout = QVBoxLayout(box)
        layout.setContentsMargins(0, 0, 0, 0)
        self.table = QTableWidget(0, 3)
        self.table.setHorizontalHeaderLabels(["operation", "px", "shape"])
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.setSelectionBehavior(QTableWidget.SelectRows)
        self.table.setSelectionMode(QTableWidget.SingleSelection)
        self.table.setSizeAdjustPolicy(QTableWidget.AdjustToContents)
        self.table.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        layout.addWidget(self.table)
        buttons = QHBoxLayout()
        self.add_button = QToolButton(text="Add")
        self.remove_button = QToolButton(text="Remove")
        self.up_button = QToolButton(text="Up")
        self.down_button = QToolButton(text="Down")
        self.add_button.setToolTip("Add an operation (a copy of the selected one)")
        self.remove_button.setToolTip("Remove the selected operation")
        self.up_button.setToolTip("Move the selected operation earlier")
        self.down_button.setToolTip("Move the selected operation later")
        for button in (self.add_button, self.remove_button, self.up_button, self.down_button):
            buttons.addWidget(button)
        buttons.addStretch(1)
        layout.addLayout(buttons)
        self.add_button.clicked.connect(self.add_row)
        self.remove_button.clicked.connect(self.remove_row)
        self.up_button.clicked.connect(lambda: self.move_row(-1))
        self.down_button.clicked.connect(lambda: self.move_row(1))
        self._ops: tuple[MorphOp, ...] = ()
        return box

    def value(self) -> tuple[MorphOp, ...]:
        return self._ops

    def set_value(self, value) -> None:
        self._ops = tuple(value)
        self._fill()

    def _fill(self) -> None:
        if self.table.rowCount() == len(self._ops):
            for row, op in enumerate(self._ops):
                kind, size, shape = (self.table.cellWidget(row, c) for c in range(3))
                with _Blocked(kind, size, shape):
                    kind.setCurrentText(op.op)
                    size.setValue(op.size)
                    shape.setCurrentText(op.shape)
            self._update_buttons()
            return
        self.table.setRowCount(len(self._ops))
        for row, op in enumerate(self._ops):
            kind = QComboBox()
            kind.addItems(MORPH_OPERATIONS)
            kind.setCurrentText(op.op)
            size = QSpinBox()
            size.setRange(*MORPH_SIZE_LIMITS)
            size.setValue(op.size)
            shape = QComboBox()
            shape.addItems(MORPH_SHAPES)
            shape.setCurrentText(op.shape)
            kind.currentTextChanged.connect(lambda _t, r=row: self._edit_row(r))
            size.valueChanged.connect(lambda _v, r=row: self._edit_row(r))
            shape.currentTextChanged.connect(lambda _t, r=row: self._edit_row(r))
            self.table.setCellWidget(row, 0, kind)
            self.table.setCellWidget(row, 1, size)
            self.table.setCellWidget(row, 2, shape)
        self.table.resizeRowsToContents()
        height = self.table.horizontalHeader().height() + sum(self.table.rowHeight(r) for r in range(len(self._ops)))
        self.table.setFixedHeight(height + 4)
        self._update_buttons()

    def _update_buttons(self) -> None:
        full = self.param.maximum is not None and len(self._ops) >= self.param.maximum
        self.add_button.setEnabled(not full)
        for button in (self.remove_button, self.up_button, self.down_button):
            button.setEnabled(bool(self._ops))

    def _row_op(self, row: int) -> MorphOp:
        return MorphOp(self.table.cellWidget(row, 0).currentText(), self.table.cellWidget(row, 1).value(),
                       self.table.cellWidget(row, 2).currentText())

    def _edit_row(self, row: int) -> None:
        ops = list(self._ops)
        ops[row] = self._row_op(row)
        self.on_change(tuple(ops))

    def _selected(self) -> int:
        row = self.table.currentRow()
        return row if 0 <= row < len(self._ops) else len(self._ops) - 1

    def add_row(self) -> None:
        """Append a copy of the selected operation (or a 3 px elliptic close)."""
        ops = list(self._ops)
        ops.append(ops[self._selected()] if ops else MorphOp("close", 3, "ellipse"))
        self.on_change(tuple(ops))

    def remove_row(self) -> None:
        if self._ops:
            ops = list(self._ops)
            del ops[self._selected()]
            self.on_change(tuple(ops))

    def move_row(self, delta: int) -> None:
        row = self._selected()
        target = row + delta
        if self._ops and 0 <= target < len(self._ops):
            ops = list(self._ops)
            ops[row], ops[target] = ops[target], ops[row]
            self.on_change(tuple(ops))
            self.table.selectRow(target)


class TemplatesEditor(Editor):
    """Thumbnails of the templates, each with a delete button; new ones are cut by dragging a
    box on the player's image (T)."""

    def build(self) -> QWidget:
        box = QWidget()
        self.layout = QVBoxLayout(box)
        self.layout.setContentsMargins(0, 0, 0, 0)
        self.strip = QHBoxLayout()
        self.strip.setSpacing(6)
        self.layout.addLayout(self.strip)
        self.hint = QLabel()
        self.hint.setWordWrap(True)
        self.layout.addWidget(self.hint)
        self._refs: tuple[TemplateRef, ...] = ()
        self.delete_buttons: list[QToolButton] = []
        self.thumbnails: list[QLabel] = []
        return box

    def value(self) -> tuple[TemplateRef, ...]:
        return self._refs

    def set_value(self, value) -> None:
        self._refs = tuple(value)
        while self.strip.count():
            item = self.strip.takeAt(0)
            if item.widget() is not None:
                item.widget().deleteLater()
        self.delete_buttons, self.thumbnails = [], []
        for i, ref in enumerate(self._refs):
            cell = QFrame()
            cell.setFrameShape(QFrame.StyledPanel)
            column = QVBoxLayout(cell)
            column.setContentsMargins(2, 2, 2, 2)
            thumb = QLabel()
            thumb.setFixedSize(QSize(THUMBNAIL_PX, THUMBNAIL_PX))
            thumb.setAlignment(Qt.AlignCenter)
            try:
                image = load_template(ref.path)
                qimage = QImage(image.data, image.shape[1], image.shape[0], image.strides[0], QImage.Format_Grayscale8)
                thumb.setPixmap(QPixmap.fromImage(qimage.copy()).scaled(
                    THUMBNAIL_PX, THUMBNAIL_PX, Qt.KeepAspectRatio, Qt.FastTransformation))
                thumb.setToolTip(f"{ref.path}\n{ref.size} px" + (
                    f" cut at x {ref.center[0]:.1f}, y {ref.center[1]:.1f}" if ref.center else ""))
            except UtmrError as failure:
                thumb.setText("missing")
                thumb.setToolTip(str(failure))
            delete = QToolButton()
            delete.setText(f"Delete {i + 1}")
            delete.setToolTip(f"Delete template {i + 1}")
            delete.clicked.connect(lambda _=False, index=i: self.delete(index))
            column.addWidget(thumb, 0, Qt.AlignHCenter)
            column.addWidget(delete, 0, Qt.AlignHCenter)
            self.strip.addWidget(cell)
            self.thumbnails.append(thumb)
            self.delete_buttons.append(delete)
        self.strip.addStretch(1)
        limit = int(self.param.maximum) if self.param.maximum is not None else None
        room = "" if limit is None else f" ({len(self._refs)} of {limit})"
        self.hint.setText(f"Drag a box on the image in template mode (T) to cut one{room}.")

    def delete(self, index: int) -> None:
        refs = list(self._refs)
        del refs[index]
        self.on_change(tuple(refs))


EDITORS: dict[str, type[Editor]] = {
    "float": FloatEditor,
    "int": IntEditor,
    "bool": BoolEditor,
    "choice": ChoiceEditor,
    "range": RangeEditor,
    "point": PointEditor,
    "morph_ops": MorphOpsEditor,
    "templates": TemplatesEditor,
}
"""The editor class for each parameter kind of the schema."""


class StageGroup(QFrame):
    """A stage's collapsible group: header (on/off box, expand arrow, label) and its editors."""

    def __init__(self, stage: Stage, parent: QWidget | None = None):
        super().__init__(parent)
        self.stage = stage
        self.setFrameShape(QFrame.StyledPanel)
        self.setObjectName(f"stage_{stage.name}")
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 2, 4, 2)
        layout.setSpacing(2)
        header = QHBoxLayout()
        self.enabled_box = QCheckBox()
        self.enabled_box.setToolTip(f"{stage.name}.enabled: run the {stage.label.lower()} stage")
        self.enabled_box.setVisible(stage.can_disable)
        self.expand_button = QToolButton()
        self.expand_button.setText(stage.label)
        self.expand_button.setToolTip(stage.help)
        self.expand_button.setToolButtonStyle(Qt.ToolButtonTextBesideIcon)
        self.expand_button.setAutoRaise(True)
        self.expand_button.setCheckable(True)
        self.expand_button.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Fixed)
        header.addWidget(self.enabled_box)
        header.addWidget(self.expand_button, 1)
        layout.addLayout(header)
        self.content = QWidget()
        self.form = QFormLayout(self.content)
        self.form.setContentsMargins(18, 0, 0, 2)
        self.form.setFieldGrowthPolicy(QFormLayout.AllNonFixedFieldsGrow)
        layout.addWidget(self.content)
        self.error_label = QLabel()
        self.error_label.setWordWrap(True)
        self.error_label.setStyleSheet("color: #d04040;")
        self.error_label.setVisible(False)
        layout.addWidget(self.error_label)
        self.expand_button.toggled.connect(self.set_expanded)
        self.set_expanded(False)

    def set_expanded(self, expanded: bool) -> None:
        with _Blocked(self.expand_button):
            self.expand_button.setChecked(expanded)
        self.expand_button.setArrowType(Qt.DownArrow if expanded else Qt.RightArrow)
        self.content.setVisible(expanded)

    def expanded(self) -> bool:
        return self.expand_button.isChecked()

    def show_error(self, text: str | None, note: bool = False) -> None:
        """Show ``text`` under the stage (red; grey for a ``note``), or nothing for None."""
        self.error_label.setText(text or "")
        self.error_label.setStyleSheet("color: #606060;" if note else "color: #d04040;")
        self.error_label.setVisible(bool(text))


def _label_text(param: Param) -> str:
    """``"low threshold (gradient)"``: the name, and the unit unless the name ends with it."""
    name = param.name.replace("_", " ")
    if not param.unit or name.endswith(f" {param.unit}"):
        return name
    return f"{name} ({param.unit})"


class ParameterPanel(QWidget):
    """Editors for every parameter of :data:`SCHEMA` (see the module docstring)."""

    params_edited = pyqtSignal(object)

    def __init__(self, params: Params | None = None, parent: QWidget | None = None):
        super().__init__(parent)
        self.schema = schema_module.SCHEMA
        self.params = params if params is not None else Params.defaults()
        self.groups: dict[str, StageGroup] = {}
        self.editors: dict[str, Editor] = {}
        self.enabled_boxes: dict[str, QCheckBox] = {}
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(3)
        for stage in self.schema:
            group = StageGroup(stage, self)
            self.groups[stage.name] = group
            if stage.can_disable:
                self.enabled_boxes[stage.name] = group.enabled_box
                group.enabled_box.toggled.connect(lambda on, s=stage.name: self._edit(f"{s}.enabled", on))
            for param in stage.params:
                editor = EDITORS[param.kind](param, lambda value, path=param.path: self._edit(path, value))
                label = QLabel(_label_text(param))
                label.setToolTip(param.help)
                label.setWordWrap(True)
                group.form.addRow(label, editor.widget)
                self.editors[param.path] = editor
            layout.addWidget(group)
        layout.addStretch(1)
        self.set_params(self.params)

    def widget_for(self, path: str) -> QWidget:
        """The widget editing ``"stage.name"`` (``"stage.enabled"``: the stage's on/off box)."""
        stage, _, name = path.partition(".")
        if name == "enabled":
            return self.enabled_boxes[stage]
        return self.editors[path].widget

    def set_params(self, params: Params) -> None:
        """Show ``params`` in every editor (emits nothing)."""
        self.params = params
        for stage in self.schema:
            group = self.groups[stage.name]
            with _Blocked(group.enabled_box):
                group.enabled_box.setChecked(params.enabled(stage.name))
            group.content.setEnabled(params.enabled(stage.name))
            group.show_error(None)
            for param in stage.params:
                self.editors[param.path].set_value(params[stage.name][param.name])

    def set_value(self, path: str, value: Any) -> bool:
        """Change one parameter as if the user had edited it; False if the schema refused it."""
        return self._edit(path, value)

    def expand(self, stage: str, expanded: bool = True) -> None:
        self.groups[stage].set_expanded(expanded)

    def _edit(self, path: str, value: Any) -> bool:
        stage, _, name = path.partition(".")
        group = self.groups[stage]
        value, note = held_in_order(group.stage, name, value, self.params[stage])
        try:
            params = self.params.replace({path: value})
        except PresetError as refusal:
            self.set_params(self.params)
            kept = self.params.enabled(stage) if name == "enabled" else self.params.get(path)
            group.show_error(f"{refusal}: refused, {name} stays {_num(kept)}")
            return False
        self.params = params
        group.show_error(note, note=True)
        if path.endswith(".enabled"):
            group.content.setEnabled(bool(value))
        else:
            self.editors[path].set_value(params.get(path))
        self.params_edited.emit(params)
        return True
