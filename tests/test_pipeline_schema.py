"""The parameter schema: one declaration, consistent defaults, paths, search space."""

import math

import pytest

from utmr.pipeline.schema import (
    KINDS,
    SCHEMA,
    STAGE_NAMES,
    MorphOp,
    TemplateRef,
    TUNABLE_KINDS,
    param_by_path,
    search_space,
    stage_by_name,
)

CHAIN_ORDER = ("slicing", "filter", "edges", "morphology", "mask", "second_pass", "templates", "blobs",
               "dog", "motion", "grouping", "tracking", "wire", "walls", "tip", "risk")


def test_stages_in_chain_order_with_unique_parameter_names():
    assert STAGE_NAMES == CHAIN_ORDER
    for stage in SCHEMA:
        names = [p.name for p in stage.params]
        assert len(names) == len(set(names)), stage.name
        assert "enabled" not in names
        assert stage.label and stage.help


def test_every_parameter_is_fully_declared_and_its_default_validates():
    for stage in SCHEMA:
        for p in stage.params:
            assert p.stage == stage.name
            assert p.kind in KINDS, p.path
            assert p.help, p.path
            assert p.validate(p.default) == p.default, p.path
            if p.kind in ("float", "int", "range"):
                assert p.minimum is not None and p.maximum is not None and p.minimum < p.maximum, p.path
                assert p.step is not None and 0 < p.step <= p.maximum - p.minimum, p.path
            if p.kind == "choice":
                assert p.default in p.choices, p.path


def test_param_by_path_and_readable_errors():
    p = param_by_path("edges.low_threshold")
    assert (p.stage, p.name, p.kind) == ("edges", "low_threshold", "float")
    assert param_by_path("risk.enabled").kind == "bool"
    with pytest.raises(KeyError, match="unknown stage 'nope'"):
        param_by_path("nope.x")
    with pytest.raises(KeyError, match="stage edges has: enabled, low_threshold"):
        param_by_path("edges.lowthreshold")
    with pytest.raises(KeyError, match="stage.name"):
        param_by_path("edges")
    assert stage_by_name("mask").param("seed").kind == "point"


@pytest.mark.parametrize(
    "path, value, message",
    [
        ("edges.low_threshold", 1200, "1200 is above the maximum 1000"),
        ("edges.low_threshold", -1.5, "-1.5 is below the minimum 0"),
        ("edges.low_threshold", "10", "not a finite number"),
        ("edges.low_threshold", math.nan, "not a finite number"),
        ("edges.low_threshold", True, "not a finite number"),
        ("slicing.offset", 1.5, "not an integer"),
        ("slicing.equalize", 1, "not true or false"),
        ("edges.aperture", 4, "not one of 3, 5, 7"),
        ("edges.aperture", "3", "not one of 3, 5, 7"),
        ("slicing.boost_range", [200, 100], "low 200 is above high 100"),
        ("slicing.boost_range", [0, 300], "300 is above the maximum 255"),
        ("slicing.boost_range", [0.5, 3], "0.5 is not an integer"),
        ("slicing.boost_range", [1], "not a \\[low, high\\] pair"),
        ("mask.seed", [1, -2], "negative coordinate"),
        ("mask.seed", "auto", "not an \\[x, y\\] pair"),
        ("morphology.ops", [{"op": "shrink", "size": 3, "shape": "rect"}], "\\[0\\].op: 'shrink' is not one of"),
        ("morphology.ops", [{"op": "close", "size": 0, "shape": "rect"}], "\\[0\\].size"),
        ("morphology.ops", [{"op": "close", "size": 3}], "missing key 'shape'"),
        ("morphology.ops", [{"op": "close", "size": 3, "shape": "rect", "x": 1}], "unknown key 'x'"),
        ("templates.templates", [{"path": "a.png", "center": None, "size": 8}], "odd integer"),
        ("templates.templates", [{"path": "a.png", "center": None, "size": 7}] * 5, "at most 4"),
    ],
)
def test_validation_refuses_with_a_message(path, value, message):
    with pytest.raises(ValueError, match=message):
        param_by_path(path).validate(value)


def test_validation_normalises_values():
    assert param_by_path("edges.low_threshold").validate(40) == 40.0
    assert isinstance(param_by_path("edges.low_threshold").validate(40), float)
    assert param_by_path("slicing.boost_range").validate([10, 20]) == (10, 20)
    assert param_by_path("blobs.area_range").validate([3, 50]) == (3.0, 50.0)
    assert param_by_path("mask.seed").validate([4, 5.5]) == (4.0, 5.5)
    assert param_by_path("mask.seed").validate(None) is None
    ops = param_by_path("morphology.ops").validate([{"op": "dilate", "size": 5, "shape": "cross"}])
    assert ops == (MorphOp("dilate", 5, "cross"),)
    refs = param_by_path("templates.templates").validate([{"path": "t.png", "center": [3, 4], "size": 7}])
    assert refs == (TemplateRef("t.png", (3.0, 4.0), 7),)


def test_search_space_has_ranges_and_steps_and_no_list_kinds():
    space = search_space()
    paths = [d.path for d in space]
    assert "edges.low_threshold" in paths and "edges.enabled" in paths
    assert "mask.seed" not in paths and "morphology.ops" not in paths and "templates.templates" not in paths
    for dim in space:
        assert dim.param.kind in TUNABLE_KINDS
        if dim.param.kind in ("bool", "choice"):
            assert dim.values
        else:
            assert dim.values is None and dim.param.step > 0
    only = search_space(("risk",))
    assert {d.path for d in only} == {"risk.enabled", "risk.danger_mm", "risk.medium_mm", "risk.safe_mm"}
    assert "blobs.min_inertia" in paths and "blobs.max_inertia" not in paths, "upper limits are not tuned"
