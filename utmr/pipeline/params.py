"""Parameter values for the chain, preset files and ``--set`` overrides, all from the schema.

A :class:`Params` is an immutable mapping ``stage -> {"enabled": bool, name: value}`` holding a
value for every parameter of :data:`~utmr.pipeline.schema.SCHEMA`, each validated and
normalised (tuples, :class:`~utmr.pipeline.schema.MorphOp`,
:class:`~utmr.pipeline.schema.TemplateRef` with an absolute path).

A preset file is versioned JSON::

    {"format": "utmr.preset", "version": 1, "name": "...", "description": "...",
     "stages": {"slicing": {"enabled": true, "offset": 0, ...}, ...}}

``name`` and ``description`` are optional; everything else is required, except parameters the
schema declares ``required=False`` (added after presets were first written), which take their
default when missing, and stages the schema declares ``required=False``, which take their
defaults when missing. Loading refuses unknown keys, missing keys, wrong types and out-of-range
values with a :class:`PresetError` naming the file and the field
(``kcl.json: stages.edges.low_threshold: 1200 is above the maximum 1000``).
Template image paths are written relative to the preset file and resolved against it on
loading. Saving is atomic and a save/load round trip gives back equal parameters and the same
bytes.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from utmr.atomic import atomic_write_text, refuse_existing
from utmr.errors import UtmrError
from utmr.pipeline.markers import load_template
from utmr.pipeline.schema import (
    SCHEMA,
    STAGE_NAMES,
    Param,
    Stage,
    TemplateRef,
    enabled_param,
    param_by_path,
    stage_by_name,
)

FORMAT = "utmr.preset"
VERSION = 1
_OPTIONAL_TOP = ("name", "description")
_REQUIRED_TOP = ("format", "version", "stages")


class PresetError(UtmrError):
    """A preset, parameter value or ``--set`` override that does not fit the schema."""


def _resolve_templates(value: tuple[TemplateRef, ...], base_dir: Path | None) -> tuple[TemplateRef, ...]:
    if base_dir is None:
        return value
    return tuple(
        TemplateRef(str((base_dir / t.path).resolve()) if not os.path.isabs(t.path) else t.path, t.center, t.size)
        for t in value
    )


def _check_order(stage: Stage, values: Mapping[str, Any]) -> str | None:
    for names in stage.ordered:
        for a, b in zip(names, names[1:]):
            if stage.strict_order and values[a] >= values[b]:
                return f"{a} {_num(values[a])} must be below {b} {_num(values[b])}"
            if values[a] > values[b]:
                return f"{a} {_num(values[a])} must not exceed {b} {_num(values[b])}"
    return None


def _num(v: Any) -> str:
    return str(int(v)) if isinstance(v, float) and v.is_integer() else str(v)


class Params(Mapping):
    """Validated values of every parameter, by stage. Immutable and hashable.

    ``params["edges"]["low_threshold"]``, ``params.get("edges.low_threshold")`` and
    ``params.enabled("edges")`` read values; :meth:`replace` gives a changed copy.
    """

    __slots__ = ("_stages", "_keys", "_hash")

    def __init__(self, stages: Mapping[str, Mapping[str, Any]], *, _validated: bool = False):
        if not _validated:
            stages = _validate_stages(stages, "<memory>", None)
        self._stages = {name: MappingProxyType(dict(stages[name])) for name in STAGE_NAMES}
        self._keys = {name: tuple(self._stages[name].items()) for name in STAGE_NAMES}
        self._hash = hash(tuple(self._keys.values()))

    @classmethod
    def defaults(cls) -> "Params":
        """Every stage at its default enabled state and every parameter at its default."""
        stages = {}
        for stage in SCHEMA:
            values = {"enabled": stage.default_enabled}
            values.update({p.name: p.validate(p.default) for p in stage.params})
            stages[stage.name] = values
        return cls(stages, _validated=True)

    @classmethod
    def from_document(cls, doc: Any, *, source: str = "<memory>", base_dir: Path | None = None) -> "Params":
        """Parameters from a parsed preset document (see the module docstring). Raises
        :class:`PresetError` naming ``source`` and the field at fault."""
        if not isinstance(doc, dict):
            raise PresetError(f"{source}: not a preset: the top level is not a JSON object")
        if doc.get("format") != FORMAT:
            raise PresetError(f"{source}: format: {doc.get('format')!r} is not {FORMAT!r}")
        version = doc.get("version")
        if version != VERSION or isinstance(version, bool):
            raise PresetError(f"{source}: version: {version!r} is not a known version (known: {VERSION})")
        for key in doc:
            if key not in _REQUIRED_TOP + _OPTIONAL_TOP:
                raise PresetError(f"{source}: {key}: unknown key (known: {', '.join(_REQUIRED_TOP + _OPTIONAL_TOP)})")
        for key in _REQUIRED_TOP:
            if key not in doc:
                raise PresetError(f"{source}: {key}: missing")
        for key in _OPTIONAL_TOP:
            if key in doc and not isinstance(doc[key], str):
                raise PresetError(f"{source}: {key}: {doc[key]!r} is not a string")
        return cls(_validate_stages(doc["stages"], source, base_dir), _validated=True)

    def to_document(self, *, relative_to: Path | None = None, name: str | None = None,
                    description: str | None = None) -> dict:
        """The preset document (JSON-ready). Template paths are made relative to the folder
        ``relative_to`` when given, else written as held (absolute). Parameters declared
        ``required=False`` are left out while at their default, and so are stages declared
        ``required=False`` while wholly at their defaults, so presets written before they
        existed stay as they are when saved again."""
        doc: dict[str, Any] = {"format": FORMAT, "version": VERSION}
        if name is not None:
            doc["name"] = name
        if description is not None:
            doc["description"] = description
        stages = {}
        for stage in SCHEMA:
            values = self._stages[stage.name]
            out = {"enabled": values["enabled"]}
            for p in stage.params:
                if p.required or values[p.name] != p.validate(p.default):
                    out[p.name] = p.to_json(values[p.name], relative_to)
            if stage.required or values["enabled"] != stage.default_enabled or any(
                    values[p.name] != p.validate(p.default) for p in stage.params):
                stages[stage.name] = out
        doc["stages"] = stages
        return doc

    def __getitem__(self, stage: str) -> Mapping[str, Any]:
        return self._stages[stage]

    def __iter__(self) -> Iterator[str]:
        return iter(STAGE_NAMES)

    def __len__(self) -> int:
        return len(STAGE_NAMES)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Params):
            return NotImplemented
        return self._keys == other._keys

    def __hash__(self) -> int:
        return self._hash

    def __repr__(self) -> str:
        changed = self.diff(Params.defaults())
        return f"Params({', '.join(f'{p}={self.get(p)!r}' for p in changed) or 'defaults'})"

    def get(self, path: str, default: Any = None) -> Any:  # type: ignore[override]
        """The value at ``"stage.name"`` (or ``"stage.enabled"``); ``KeyError`` if the path is
        not in the schema. (A Mapping ``get(stage)`` also works and returns the stage.)"""
        if "." not in path:
            return self._stages.get(path, default)
        param_by_path(path)
        stage, _, name = path.partition(".")
        return self._stages[stage][name]

    def enabled(self, stage: str) -> bool:
        return bool(self._stages[stage]["enabled"])

    def stage_key(self, stage: str) -> tuple:
        """A hashable key of the stage's values (for caching its output)."""
        return self._keys[stage]

    def replace(self, changes: Mapping[str, Any] | None = None, **by_stage: Mapping[str, Any]) -> "Params":
        """A copy with ``{"stage.name": value, ...}`` changed, each value validated; raises
        :class:`PresetError` naming the path. ``by_stage`` is ``stage={name: value}``."""
        items = dict(changes or {})
        for stage, values in by_stage.items():
            items.update({f"{stage}.{k}": v for k, v in values.items()})
        stages = {name: dict(values) for name, values in self._stages.items()}
        for path, value in items.items():
            try:
                param = param_by_path(path)
            except KeyError as error:
                raise PresetError(str(error.args[0])) from None
            if param.name == "enabled" and not stage_by_name(param.stage).can_disable and value is not True:
                raise PresetError(f"{path}: the {param.stage} stage cannot be switched off")
            try:
                stages[param.stage][param.name] = param.validate(value)
            except ValueError as error:
                raise PresetError(f"{path}: {error}") from None
        for stage in SCHEMA:
            problem = _check_order(stage, stages[stage.name])
            if problem:
                raise PresetError(f"{stage.name}: {problem}")
        return Params(stages, _validated=True)

    def diff(self, other: "Params") -> list[str]:
        """Paths (``"stage.name"``) whose values differ from ``other``, in schema order."""
        out = []
        for stage in SCHEMA:
            for name in ("enabled",) + stage.names:
                if self._stages[stage.name][name] != other._stages[stage.name][name]:
                    out.append(f"{stage.name}.{name}")
        return out


def _validate_stages(stages: Any, source: str, base_dir: Path | None) -> dict[str, dict[str, Any]]:
    if not isinstance(stages, Mapping):
        raise PresetError(f"{source}: stages: not an object of stages")
    for name in stages:
        if name not in STAGE_NAMES:
            raise PresetError(f"{source}: stages.{name}: unknown stage (known: {', '.join(STAGE_NAMES)})")
    out = {}
    for stage in SCHEMA:
        where = f"stages.{stage.name}"
        if stage.name not in stages and stage.required:
            raise PresetError(f"{source}: {where}: missing")
        given = stages[stage.name] if stage.name in stages else dict(
            [("enabled", stage.default_enabled)] + [(p.name, p.default) for p in stage.params])
        if not isinstance(given, Mapping):
            raise PresetError(f"{source}: {where}: not an object of parameters")
        known = ("enabled",) + stage.names
        for key in given:
            if key not in known:
                raise PresetError(f"{source}: {where}.{key}: unknown parameter (known: {', '.join(known)})")
        values = {}
        for param in (enabled_param(stage.name),) + stage.params:
            if param.name not in given and param.required:
                raise PresetError(f"{source}: {where}.{param.name}: missing")
            try:
                values[param.name] = param.validate(given.get(param.name, param.default))
            except ValueError as error:
                raise PresetError(f"{source}: {where}.{param.name}: {error}") from None
        if not stage.can_disable and not values["enabled"]:
            raise PresetError(f"{source}: {where}.enabled: the {stage.name} stage cannot be switched off")
        problem = _check_order(stage, values)
        if problem:
            raise PresetError(f"{source}: {where}: {problem}")
        for param in stage.params:
            if param.kind == "templates":
                values[param.name] = _resolve_templates(values[param.name], base_dir)
        out[stage.name] = values
    return out


def load_preset(path: str | os.PathLike, *, check_templates: bool = True) -> Params:
    """Read and validate a preset file. Template paths are resolved against the preset's folder
    and, with ``check_templates``, each must be a readable image of its ``size``. Raises
    :class:`PresetError` naming the file and the field."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as error:
        raise PresetError(f"{p}: cannot read: {error.strerror or error}") from None
    except UnicodeDecodeError:
        raise PresetError(f"{p}: not a preset: not UTF-8 text") from None
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except (json.JSONDecodeError, ValueError) as error:
        raise PresetError(f"{p}: not valid JSON: {error}") from None
    params = Params.from_document(doc, source=str(p), base_dir=p.resolve().parent)
    if check_templates:
        for stage in SCHEMA:
            for param in stage.params:
                if param.kind != "templates":
                    continue
                for i, ref in enumerate(params[stage.name][param.name]):
                    where = f"{p}: stages.{stage.name}.{param.name}[{i}]"
                    try:
                        image = load_template(ref.path)
                    except UtmrError as error:
                        raise PresetError(f"{where}.path: {error}") from None
                    if image.shape != (ref.size, ref.size):
                        raise PresetError(f"{where}.size: {ref.size} but {ref.path} is "
                                          f"{image.shape[1]} x {image.shape[0]} px")
    return params


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed in a preset")


def preset_text(params: Params, path: str | os.PathLike, *, name: str | None = None,
                description: str | None = None) -> str:
    """The exact text :func:`save_preset` writes for ``params`` at ``path``."""
    doc = params.to_document(relative_to=Path(path).resolve().parent, name=name, description=description)
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def save_preset(params: Params, path: str | os.PathLike, *, force: bool = False,
                name: str | None = None, description: str | None = None) -> Path:
    """Write ``params`` as a preset file atomically; refuses an existing file unless ``force``.
    Template paths are written relative to the preset's folder."""
    refuse_existing(path, force)
    return atomic_write_text(path, preset_text(params, path, name=name, description=description))


_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")


def _parse_text(param: Param, text: str) -> Any:
    t = text.strip()
    low = t.lower()
    if param.kind == "bool":
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise ValueError(f"{text!r} is not true or false")
    if param.kind in ("morph_ops", "templates"):
        return json.loads(t)
    if param.kind == "point" and low in ("none", "auto", "null", ""):
        return None
    if param.kind in ("range", "point"):
        parts = [s for s in t.strip("[]()").split(",")]
        if len(parts) != 2:
            raise ValueError(f"{text!r} is not a pair 'a,b'")
        return [_number(s, param.integer if param.kind == "range" else False) for s in parts]
    if param.kind == "choice":
        for choice in param.choices or ():
            if str(choice) == t:
                return choice
        return t
    return _number(t, param.kind == "int")


def _number(text: str, integer: bool) -> int | float:
    t = text.strip()
    try:
        return int(t) if integer else float(t)
    except ValueError:
        raise ValueError(f"{text!r} is not {'an integer' if integer else 'a number'}") from None


def parse_override(text: str) -> tuple[str, Any]:
    """``"stage.name=value"`` -> ``(path, value)`` with the value parsed and validated for that
    parameter's kind: numbers, ``true``/``false``, a choice, ``lo,hi`` for a range, ``x,y`` or
    ``auto`` for a point, JSON for lists. Raises :class:`PresetError` naming the override."""
    path, sep, raw = text.partition("=")
    path = path.strip()
    if not sep:
        raise PresetError(f"--set {text!r}: expected stage.name=value")
    try:
        param = param_by_path(path)
    except KeyError as error:
        raise PresetError(f"--set {text!r}: {error.args[0]}") from None
    try:
        return path, param.validate(_parse_text(param, raw))
    except (ValueError, json.JSONDecodeError) as error:
        raise PresetError(f"--set {text!r}: {error}") from None


def apply_overrides(params: Params, overrides: list[str] | tuple[str, ...]) -> Params:
    """``params`` with every ``"stage.name=value"`` of ``overrides`` applied, in order."""
    changes = dict(parse_override(o) for o in overrides)
    try:
        return params.replace(changes)
    except PresetError as error:
        raise PresetError(f"--set: {error}") from None
