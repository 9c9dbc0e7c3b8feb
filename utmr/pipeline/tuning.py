"""Parameter search: tune the chain's parameters on scans whose truth is known.

The search space is :func:`~utmr.pipeline.schema.search_space` (every ``float``, ``int``,
``bool``, ``choice`` and ``range`` parameter and the stage on/off switches) of the stages
chosen (default :data:`DETECTION_STAGES`, the stages the detections depend on), or only the
``paths`` given. A candidate :class:`~utmr.pipeline.params.Params` is run over every labelled
frame of every :class:`TuneCase` (a scan's display frames, as :func:`detect_scan` runs them,
with its truth); its detections (:attr:`FrameResult.detected_xy`) are scored against the truth
with :func:`utmr.compare.scoring.score_run` (one-to-one within ``cutoff_mm``) and an
:class:`Objective` turns the scores of all cases into one number to maximise. The truth is
only ever used for scoring: the chain never sees it.

Methods (both deterministic: the same cases, start, options and ``rng_seed`` give the same
result):

``"coordinate"`` (default)
    Coordinate descent. Each sweep visits the coordinates in an order drawn from the seeded
    generator: a number tries its value minus and plus its step size, then half and twice its
    value (thresholds have long flat stretches to cross; a ``range`` is two numbers, its low
    and high end), a ``bool`` or ``choice`` tries each other value; the first change that
    raises the objective is kept. A number's step starts at a quarter of its value (or a
    twentieth of its allowed span when the value is 0), never below the schema's ``step``, and
    halves after a visit in which nothing helped. Parameters of a switched-off stage are
    skipped while it is off. The search ends when every step is at its smallest and a whole
    sweep changed nothing, or when the budget is spent.
``"random"``
    A (1+1) random search: each trial changes one to three coordinates of the best parameters
    so far at random (numbers by a normal step of a quarter of their value or span, others
    to a random other value) and is kept when it raises the objective.

Values are put on the schema's ``step`` grid and inside its limits; candidates the schema
refuses (an ordering such as ``low_threshold <= high_threshold``) are skipped without being
counted. Every candidate run counts against the ``budget`` (identical candidates are run once).
A candidate on which the chain raises (a stage refusing a value the schema allows) is recorded
with its error and value -inf and never kept.
``progress(done, budget)`` is called after each run; ``cancel()`` returning true stops the
search with :class:`~utmr.pipeline.chain.Cancelled`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from utmr.compare.scoring import score_run
from utmr.pipeline.chain import Cancelled, Chain
from utmr.pipeline.params import Params, PresetError
from utmr.pipeline.schema import STAGE_NAMES, SearchDim, search_space, stage_by_name
from utmr.points import PointsFile, PointsFileError, check_matches_scan

DETECTION_STAGES: tuple[str, ...] = tuple(s for s in STAGE_NAMES if s not in ("walls", "tip", "risk"))
"""The stages whose parameters can change the detections (wall distance, tip angle and risk cannot)."""
METRICS = ("f1", "min_recall_precision", "recall", "precision")
COMBINES = ("mean", "min")
METHODS = ("coordinate", "random")
_IMPROVEMENT = 1e-9


@dataclass(frozen=True)
class Objective:
    """How the scores of a run become one number to maximise.

    Per case: ``metric`` (:data:`METRICS`; a rate that is undefined, e.g. precision without
    detections, counts as 0) minus ``error_weight_per_mm`` times the mean localisation error of
    the matched pairs beyond ``error_allowance_mm`` (mm). Over cases: their ``combine``
    (``"mean"``, or ``"min"`` for the worst case). Detections are matched within ``cutoff_mm``.
    """

    metric: str = "f1"
    error_weight_per_mm: float = 0.1
    error_allowance_mm: float = 0.0
    combine: str = "mean"
    cutoff_mm: float = 5.0

    def __post_init__(self) -> None:
        if self.metric not in METRICS:
            raise ValueError(f"objective metric {self.metric!r}: expected one of {', '.join(METRICS)}")
        if self.combine not in COMBINES:
            raise ValueError(f"objective combine {self.combine!r}: expected one of {', '.join(COMBINES)}")
        for name in ("error_weight_per_mm", "error_allowance_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"objective {name} {value!r}: must be a number >= 0")
        if not (math.isfinite(self.cutoff_mm) and self.cutoff_mm > 0):
            raise ValueError(f"objective cutoff_mm {self.cutoff_mm!r}: must be positive")

    def case_value(self, recall: float, precision: float, f1: float, mean_error_mm: float) -> float:
        """The objective of one case from its rates and mean error (NaN rates count as 0)."""
        rates = {name: 0.0 if math.isnan(v) else v
                 for name, v in (("recall", recall), ("precision", precision), ("f1", f1))}
        rates["min_recall_precision"] = min(rates["recall"], rates["precision"])
        penalty = 0.0
        if math.isfinite(mean_error_mm):
            penalty = self.error_weight_per_mm * max(mean_error_mm - self.error_allowance_mm, 0.0)
        return rates[self.metric] - penalty

    def combine_values(self, values: Sequence[float]) -> float:
        return float(min(values)) if self.combine == "min" else float(np.mean(values))


@dataclass(frozen=True)
class TuneCase:
    """One scan for the search: its display frames (uint8, the series window), pixel spacing
    ``(row, col)`` mm, its truth (a points file of kind truth) and the seed ``[x, y]`` px
    given to the chain (``None``: the preset's seed or the automatic one)."""

    name: str
    frames: tuple[np.ndarray, ...]
    spacing_mm: tuple[float, float]
    truth: PointsFile
    seed_xy: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.truth.kind != "truth":
            raise PointsFileError(f"{self.name}: the truth has kind {self.truth.kind!r}, not 'truth'")
        if len(self.frames) != self.truth.n_frames:
            raise PointsFileError(f"{self.name}: {len(self.frames)} frames but the truth has {self.truth.n_frames}")
        if not any(f.labelled for f in self.truth.frames):
            raise PointsFileError(f"{self.name}: the truth has no labelled frame to score")

    @classmethod
    def from_scan(cls, scan, truth: PointsFile, *, name: str | None = None,
                  seed_xy: tuple[float, float] | None = None) -> "TuneCase":
        """The case of a :class:`utmr.scan.Scan` and its truth; :class:`PointsFileError` when
        the truth does not fit the scan (size, spacing, frame count) or is not a truth file."""
        label = name or scan.name
        check_matches_scan(truth, scan, label)
        frames = tuple(scan.display(i) for i in range(scan.n_frames))
        return cls(label, frames, tuple(float(v) for v in scan.pixel_spacing_mm), truth,
                   None if seed_xy is None else (float(seed_xy[0]), float(seed_xy[1])))


@dataclass(frozen=True)
class CaseScore:
    """The score of one case under one candidate."""

    name: str
    n_truth: int
    n_detections: int
    n_correct: int
    recall: float
    precision: float
    f1: float
    mean_error_mm: float
    value: float


@dataclass(frozen=True)
class Evaluation:
    """One run of a candidate: ``index`` (0 = the start), the ``changed`` paths relative to the
    best parameters it was made from, the ``params``, the objective ``value``, the per-case
    scores and whether it became the new best (``accepted``). A candidate the chain could not
    run has ``value`` -inf, no case scores and the chain's message in ``error``."""

    index: int
    changed: tuple[str, ...]
    params: Params
    value: float
    cases: tuple[CaseScore, ...]
    accepted: bool
    error: str | None = None


@dataclass(frozen=True)
class TuneResult:
    """The outcome of :func:`tune`: the best parameters found, their value, the start's value,
    every run in order (``trace``) and the coordinates searched (``dims``, paths; a range's ends
    are ``path[0]`` and ``path[1]``)."""

    best: Params
    best_value: float
    start_value: float
    trace: tuple[Evaluation, ...]
    dims: tuple[str, ...]

    @property
    def n_evaluations(self) -> int:
        return len(self.trace)

    @property
    def best_evaluation(self) -> Evaluation:
        """The run of :attr:`best` (the last accepted one)."""
        return next(e for e in reversed(self.trace) if e.accepted)


@dataclass(frozen=True)
class _Coord:
    """One coordinate of the search: a parameter, or one end (``end`` 0 or 1) of a range."""

    dim: SearchDim
    end: int | None = None

    @property
    def name(self) -> str:
        return self.dim.path if self.end is None else f"{self.dim.path}[{self.end}]"

    @property
    def stage(self) -> str:
        return self.dim.param.stage

    @property
    def numeric(self) -> bool:
        return self.dim.values is None

    def get(self, params: Params) -> Any:
        value = params.get(self.dim.path)
        return value if self.end is None else value[self.end]

    def with_value(self, params: Params, value: Any) -> Params:
        """``params`` with this coordinate set to ``value`` (PresetError if the schema refuses)."""
        if self.end is not None:
            pair = list(params.get(self.dim.path))
            pair[self.end] = value
            value = pair
        return params.replace({self.dim.path: value})

    def snap(self, x: float) -> int | float:
        """``x`` clipped to the limits and put on the step grid (an int for int kinds)."""
        p = self.dim.param
        if p.minimum is not None:
            x = max(x, float(p.minimum))
        if p.maximum is not None:
            x = min(x, float(p.maximum))
        step = p.step or 0.0
        integer = p.kind == "int" or (p.kind == "range" and p.integer)
        if step > 0:
            base = float(p.minimum) if p.minimum is not None else 0.0
            x = base + round((x - base) / step) * step
            if p.maximum is not None and x > p.maximum:
                x -= step
        return int(round(x)) if integer else round(float(x), 10)

    def first_step(self, value: float) -> float:
        p = self.dim.param
        smallest = self.smallest_step
        if value != 0:
            return max(smallest, 0.25 * abs(value))
        if p.minimum is not None and p.maximum is not None:
            return max(smallest, 0.05 * (float(p.maximum) - float(p.minimum)))
        return 4.0 * smallest

    @property
    def smallest_step(self) -> float:
        p = self.dim.param
        integer = p.kind == "int" or (p.kind == "range" and p.integer)
        return float(p.step) if p.step else (1.0 if integer else 1e-3)


def _coords(dims: Sequence[SearchDim]) -> list[_Coord]:
    out = []
    for dim in dims:
        if dim.param.kind == "range":
            out += [_Coord(dim, 0), _Coord(dim, 1)]
        else:
            out.append(_Coord(dim))
    return out


def _active(coord: _Coord, params: Params) -> bool:
    """Whether changing ``coord`` can matter: its stage is on (its own switch always can)."""
    return coord.dim.param.name == "enabled" or params.enabled(coord.stage)


class _ChainFailed(Exception):
    """The chain raised on a frame for a candidate (the message names the case and frame)."""


class _Runner:
    """Runs candidates over the cases (one cached chain per frame), scores them, keeps the trace."""

    def __init__(self, cases: Sequence[TuneCase], objective: Objective, budget: int,
                 progress: Callable[[int, int], None] | None, cancel: Callable[[], bool] | None):
        self.cases = list(cases)
        self.objective = objective
        self.budget = budget
        self.progress = progress
        self.cancel = cancel
        self.chains: list[list[Chain | None]] = [[None] * len(c.frames) for c in self.cases]
        self.seen: dict[Params, Evaluation] = {}
        self.trace: list[Evaluation] = []
        self.best: Evaluation | None = None

    @property
    def exhausted(self) -> bool:
        return len(self.trace) >= self.budget

    def _check_cancel(self) -> None:
        if self.cancel is not None and self.cancel():
            raise Cancelled(f"tuning cancelled after {len(self.trace)} of {self.budget} runs")

    def _score(self, params: Params) -> tuple[float, tuple[CaseScore, ...]]:
        """The objective and case scores of ``params``; raises :class:`_ChainFailed`."""
        scores = []
        for case_index, case in enumerate(self.cases):
            chains = self.chains[case_index]
            found = []
            previous = None  # the tracking prior: the last frame's track, frames in order
            # with a stage taking the previous frames, unlabelled frames run too, for their track
            tracked = params.enabled("tracking") or params.enabled("motion")
            for i, (frame, truth_frame) in enumerate(zip(case.frames, case.truth.frames)):
                if not truth_frame.labelled and not tracked:
                    found.append(np.zeros((0, 2)))
                    continue
                self._check_cancel()
                if chains[i] is None:
                    chains[i] = Chain(params)
                try:
                    result = chains[i].run(frame, spacing_mm=case.spacing_mm, seed_xy=case.seed_xy, frame_index=i,
                                           params=params, previous=previous)
                except Exception as error:  # a stage refusing a value the schema allows
                    chains[i] = None
                    raise _ChainFailed(f"{case.name} frame {i}: {type(error).__name__}: {error}") from error
                found.append(result.detected_xy)
                previous = result.track
            run = score_run(case.truth, found, cutoff_mm=self.objective.cutoff_mm, truth_name=case.name)
            t = run.totals
            error = float(run.pairs.error_mm.mean()) if t.n_correct else math.nan
            value = self.objective.case_value(t.recall, t.precision, t.f1, error)
            scores.append(CaseScore(case.name, t.n_truth, t.n_detections, t.n_correct, t.recall, t.precision,
                                    t.f1, error, value))
        return self.objective.combine_values([s.value for s in scores]), tuple(scores)

    def evaluate(self, params: Params, changed: tuple[str, ...]) -> Evaluation | None:
        """Run ``params`` unless already run; ``None`` when it was run before or the budget is
        spent. The run becomes the best when it beats the best so far (``accepted``)."""
        if params in self.seen or self.exhausted:
            return None
        self._check_cancel()
        try:
            value, scores = self._score(params)
            problem = None
        except _ChainFailed as failure:
            value, scores, problem = -math.inf, (), str(failure)
        accepted = self.best is None or value > self.best.value + _IMPROVEMENT
        evaluation = Evaluation(len(self.trace), changed, params, value, scores, accepted, problem)
        self.seen[params] = evaluation
        self.trace.append(evaluation)
        if accepted:
            self.best = evaluation
        if self.progress is not None:
            self.progress(len(self.trace), self.budget)
        return evaluation


def _numeric_candidates(coord: _Coord, params: Params, step: float) -> list[Params]:
    """``value - step``, ``value + step``, then half and twice the value (distinct, valid)."""
    value = float(coord.get(params))
    out, tried = [], {coord.get(params)}
    for x in (value - step, value + step, 0.5 * value, 2.0 * value):
        snapped = coord.snap(x)
        if snapped in tried:
            continue
        tried.add(snapped)
        try:
            out.append(coord.with_value(params, snapped))
        except PresetError:
            continue
    return out


def _other_values(coord: _Coord, params: Params) -> list[Params]:
    out = []
    for value in coord.dim.values:
        if type(value) is type(coord.get(params)) and value == coord.get(params):
            continue
        try:
            out.append(coord.with_value(params, value))
        except PresetError:
            continue
    return out


def _coordinate_descent(runner: _Runner, coords: list[_Coord], rng: np.random.Generator) -> None:
    steps = {c.name: c.first_step(float(c.get(runner.best.params))) for c in coords if c.numeric}
    while not runner.exhausted:
        changed_any = False
        for k in rng.permutation(len(coords)):
            coord = coords[int(k)]
            best = runner.best.params
            if not _active(coord, best):
                continue
            if coord.numeric:
                candidates = _numeric_candidates(coord, best, steps[coord.name])
            else:
                candidates = _other_values(coord, best)
            improved = False
            for candidate in candidates:
                result = runner.evaluate(candidate, (coord.dim.path,))
                if result is not None and result.accepted:
                    improved = changed_any = True
                    break
            if runner.exhausted:
                return
            if coord.numeric and not improved:
                steps[coord.name] = max(steps[coord.name] / 2.0, coord.smallest_step)
        active = [c for c in coords if c.numeric and _active(c, runner.best.params)]
        if not changed_any and all(steps[c.name] <= c.smallest_step for c in active):
            return


def _random_search(runner: _Runner, coords: list[_Coord], rng: np.random.Generator) -> None:
    misses = 0
    while not runner.exhausted and misses < 50 * max(len(coords), 1):
        best = runner.best.params
        active = [c for c in coords if _active(c, best)]
        count = min(len(active), 1 + int(rng.integers(0, 3)))
        candidate, changed = best, []
        for k in rng.choice(len(active), size=count, replace=False):
            coord = active[int(k)]
            if coord.numeric:
                value = float(coord.get(candidate))
                scale = coord.first_step(value)
                new = coord.snap(value + rng.normal(0.0, scale))
            else:
                others = [v for v in coord.dim.values if not (type(v) is type(coord.get(candidate))
                                                              and v == coord.get(candidate))]
                new = others[int(rng.integers(len(others)))] if others else coord.get(candidate)
            try:
                candidate = coord.with_value(candidate, new)
            except PresetError:
                continue
            changed.append(coord.dim.path)
        if candidate == best or candidate in runner.seen:
            misses += 1
            continue
        misses = 0
        runner.evaluate(candidate, tuple(dict.fromkeys(changed)))


def search_dims(stages: Sequence[str] | None = None, paths: Sequence[str] | None = None) -> tuple[SearchDim, ...]:
    """The dimensions :func:`tune` searches: :func:`search_space` of ``stages`` (default
    :data:`DETECTION_STAGES`), limited to ``paths`` (``"stage.name"``) when given. Raises
    ``ValueError`` naming an unknown stage or a path that is not tunable."""
    chosen = DETECTION_STAGES if stages is None else tuple(stages)
    for name in chosen:
        try:
            stage_by_name(name)
        except KeyError as error:
            raise ValueError(error.args[0]) from None
    dims = search_space(chosen)
    if paths is not None:
        known = {d.path: d for d in search_space()}
        missing = [p for p in paths if p not in known]
        if missing:
            raise ValueError(f"{missing[0]!r} is not a tunable parameter (tunable: {', '.join(known)})")
        dims = tuple(d for d in dims if d.path in set(paths))
    if not dims:
        raise ValueError("nothing to tune: no tunable parameter in the stages and paths given")
    return dims


def tune(cases: Sequence[TuneCase], start: Params | None = None, *, stages: Sequence[str] | None = None,
         paths: Sequence[str] | None = None, objective: Objective | None = None, method: str = "coordinate",
         budget: int = 200, rng_seed: int = 0, progress: Callable[[int, int], None] | None = None,
         cancel: Callable[[], bool] | None = None) -> TuneResult:
    """Search parameters that maximise ``objective`` (default :class:`Objective`) over ``cases``.

    ``start`` (default :meth:`Params.defaults`) is run first; ``stages`` / ``paths`` choose the
    dimensions (:func:`search_dims`); ``method`` is ``"coordinate"`` or ``"random"`` (module
    docstring); ``budget`` (>= 1) caps the number of candidate runs, the start included;
    ``rng_seed`` seeds the order of coordinates or the random trials. Raises ``ValueError`` for
    bad options and :class:`~utmr.pipeline.chain.Cancelled` when ``cancel()`` returns true.
    """
    if not cases:
        raise ValueError("no cases to tune on")
    if method not in METHODS:
        raise ValueError(f"method {method!r}: expected one of {', '.join(METHODS)}")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ValueError(f"budget {budget!r}: must be a whole number >= 1")
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise ValueError(f"case names must differ, got {names}")
    dims = search_dims(stages, paths)
    coords = _coords(dims)
    runner = _Runner(cases, objective or Objective(), budget, progress, cancel)
    start_eval = runner.evaluate(Params.defaults() if start is None else start, ())
    rng = np.random.default_rng(rng_seed)
    if method == "coordinate":
        _coordinate_descent(runner, coords, rng)
    else:
        _random_search(runner, coords, rng)
    return TuneResult(runner.best.params, runner.best.value, start_eval.value, tuple(runner.trace),
                      tuple(c.name for c in coords))
