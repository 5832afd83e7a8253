"""The study file: a base scenario, the controllers, and the axes and samples to run it over.

A study is a YAML mapping::

    name: fig2-region              # optional; default: the file's name without .yaml
    base: paper-fig2               # a registered scenario, or a path relative to this file
    controllers: [mpc, fl]         # default [mpc]
    duration: 20.0                 # optional: simulated time (s) of every cell
    axes:                          # dotted path into the scenario -> a grid
      mpc.horizon: {values: [1.0, 2.0]}
      robot.d: {linspace: {start: 0.05, stop: 0.2, num: 4}}
      start:                       # the special axis: follower's start, leader's frame
        follower: j                # optional; default the first follower
        relative:
          x: {range: {start: -1, stop: 1, step: 0.5}}
          y: {values: [-0.5, 0.5]}
          theta: {values: [0, pi/2]}
    samples:                       # optional: points drawn at random, crossed with the grid
      method: lhs                  # random | lhs (Latin hypercube)
      n: 100
      seed: 1
      axes: {start.x: {low: -1, high: 1}, start.y: {low: -1, high: 1}}

Every key is checked; an unknown one is named with the nearest allowed key. Sizes are
bounded, from the sizes given before any value is made: at most :data:`MAX_GRID_VALUES`
values an axis, :data:`MAX_SAMPLES` samples and :data:`MAX_CELLS` cells in all.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, get_args, get_origin

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from formation_mpc.core.errors import ScenarioError
from formation_mpc.core.textfile import FileTooLarge, read_text_limited
from formation_mpc.scenarios import parse_number
from formation_mpc.scenarios.document import path_tokens
from formation_mpc.scenarios.errors import type_message
from formation_mpc.scenarios.registry import MAX_FILE_BYTES, strict_yaml

__all__ = [
    "START_AXIS",
    "START_COLUMNS",
    "Bounds",
    "Grid",
    "LinspaceSpec",
    "RangeSpec",
    "Samples",
    "StartAxis",
    "StartRelative",
    "Study",
    "StudyError",
    "load_study",
    "validate_study",
]

#: The name of the special axis of starting poses relative to the leader.
START_AXIS = "start"
#: The table's columns of the start axis (relative x, y in m and heading in rad).
START_COLUMNS = ("start_x", "start_y", "start_theta")
#: Sample axes naming the start axis's components.
START_SAMPLE_KEYS = {"start.x": "start_x", "start.y": "start_y", "start.theta": "start_theta"}
#: Most values one grid may hold; more is surely a typo.
MAX_GRID_VALUES = 100_000
#: Most points a study may sample.
MAX_SAMPLES = 100_000
#: Most cells a study may have (grid points times samples): each is built, validated and
#: kept in memory (a few kB) before anything runs, so more is refused from the sizes alone.
MAX_CELLS = 100_000
#: Significant digits kept of computed grid values (so 0.1 + 0.2 reads 0.3).
GRID_DIGITS = 12
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_PATH = re.compile(r"^[A-Za-z_][\w]*(\[\d+\])*(\.[A-Za-z_][\w]*(\[\d+\])*)*$")


class StudyError(ScenarioError):
    """A study file failed validation; ``problems`` lists ``(field, message)`` pairs."""


def tidy(value: float) -> float:
    """``value`` rounded to :data:`GRID_DIGITS` significant digits (``-0.0`` made ``0.0``)."""
    out = float(f"{value:.{GRID_DIGITS}g}")
    return 0.0 if out == 0 else out


def _number(value: object) -> float:
    return parse_number(value)


def _value(value: object) -> object:
    """A grid value: a number (expressions such as ``pi/2`` read as numbers) or as given."""
    if isinstance(value, str):
        try:
            return parse_number(value)
        except ValueError:
            return value
    if isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ValueError(f"must be finite, got {value!r}")
        return float(value)
    if isinstance(value, list | tuple):
        return [_value(v) for v in value]
    return value


Number = Annotated[float, BeforeValidator(_number)]


def _positive_count(value: object) -> int:
    number = parse_number(value)
    if number != math.floor(number) or number < 1:
        raise ValueError(f"must be a whole number >= 1, got {value!r}")
    return int(number)


PositiveCount = Annotated[int, BeforeValidator(_positive_count)]


def _at_most(limit: int, what: str) -> AfterValidator:
    """A check that a count is at most ``limit`` (the message names ``what`` is counted)."""

    def check(value: int) -> int:
        if value > limit:
            raise ValueError(f"at most {limit} {what}, got {value}")
        return value

    return AfterValidator(check)


def _no_bool(value: object) -> object:
    if isinstance(value, bool):
        raise ValueError(f"expected a whole number >= 0, got {value!r}")
    return value


def _non_negative(value: int) -> int:
    if value < 0:
        raise ValueError(f"must be a whole number >= 0, got {value}")
    return value


Seed = Annotated[int, BeforeValidator(_no_bool), AfterValidator(_non_negative)]


def _hashable(value: object) -> object:
    """A key equal for equal grid values (lists and mappings included), for spotting repeats."""
    if isinstance(value, list | tuple):
        return ("list", tuple(_hashable(v) for v in value))
    if isinstance(value, Mapping):
        return ("map", tuple(sorted((str(k), _hashable(v)) for k, v in value.items())))
    try:
        hash(value)
    except TypeError:
        return ("repr", repr(value))
    return value


def _positive_seconds(value: float) -> float:
    if not value > 0:
        raise ValueError(f"must be > 0 s, got {value:g}")
    return value


def _study_name(value: str) -> str:
    if not _NAME.match(value):
        raise ValueError(
            "must be 1-64 letters, digits, '_', '.' or '-', starting with a letter or digit, "
            f"got {value!r}"
        )
    return value


class _Section(BaseModel):
    """Base of every part of a study: frozen, unknown keys refused."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class RangeSpec(_Section):
    """``start, start + step, ...`` up to ``stop``, which is included when the steps land on it."""

    start: Number
    stop: Number
    step: Number

    @model_validator(mode="after")
    def _steps_reach(self) -> RangeSpec:
        span = self.stop - self.start
        if self.step == 0:
            raise ValueError("step: must not be 0")
        if span != 0 and (span > 0) != (self.step > 0):
            raise ValueError(
                f"step: {self.step:g} never reaches stop {self.stop:g} from start {self.start:g}"
            )
        if abs(span / self.step) > MAX_GRID_VALUES:
            raise ValueError(f"step: more than {MAX_GRID_VALUES} values from start to stop")
        return self

    def size(self) -> int:
        """The number of values (without making them)."""
        return math.floor((self.stop - self.start) / self.step + 1e-9) + 1

    def expand(self) -> list[float]:
        """The values, ``stop`` included when ``(stop - start) / step`` is whole."""
        return [tidy(self.start + i * self.step) for i in range(self.size())]


class LinspaceSpec(_Section):
    """``num`` evenly spaced values from ``start`` to ``stop``, both included."""

    start: Number
    stop: Number
    num: Annotated[PositiveCount, _at_most(MAX_GRID_VALUES, "values")]

    def size(self) -> int:
        """The number of values."""
        return self.num

    def expand(self) -> list[float]:
        """The values."""
        if self.num == 1:
            return [tidy(self.start)]
        width = (self.stop - self.start) / (self.num - 1)
        return [tidy(self.start + i * width) for i in range(self.num)]


class Grid(_Section):
    """One axis's values: exactly one of ``values``, ``range`` or ``linspace``."""

    values: list[Annotated[Any, BeforeValidator(_value)]] | None = None
    range: RangeSpec | None = None
    linspace: LinspaceSpec | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> Grid:
        given = [k for k in ("values", "range", "linspace") if getattr(self, k) is not None]
        if len(given) != 1:
            what = "none" if not given else " and ".join(given)
            raise ValueError(f"give exactly one of values, range or linspace (got {what})")
        if self.values is not None and not self.values:
            raise ValueError("values: the list is empty")
        if self.size() > MAX_GRID_VALUES:
            raise ValueError(f"at most {MAX_GRID_VALUES} values, got {self.size()}")
        seen: set[object] = set()
        for v in self.expand():
            key = _hashable(v)
            if key in seen:
                raise ValueError(f"the value {v!r} is repeated")
            seen.add(key)
        return self

    def size(self) -> int:
        """The number of values (without making them)."""
        if self.values is not None:
            return len(self.values)
        spec = self.range if self.range is not None else self.linspace
        assert spec is not None
        return spec.size()

    def expand(self) -> list[Any]:
        """The axis's values, in order."""
        if self.values is not None:
            return list(self.values)
        spec = self.range if self.range is not None else self.linspace
        assert spec is not None
        return spec.expand()


class StartRelative(_Section):
    """Start position ``x, y`` (m) and heading ``theta`` (rad), in the leader's frame at t = 0.

    ``x`` points along the leader's heading, ``y`` to its left; ``theta`` is the follower's
    heading less the leader's. ``theta`` defaults to 0 (the leader's heading).
    """

    x: Grid
    y: Grid
    theta: Grid = Field(default_factory=lambda: Grid(values=[0.0]))


class StartAxis(_Section):
    """The special axis ``start``: a follower's starting pose relative to the leader."""

    relative: StartRelative
    follower: str | None = None


class Bounds(_Section):
    """The interval ``[low, high)`` a sampled axis is drawn from."""

    low: Number
    high: Number

    @model_validator(mode="after")
    def _ordered(self) -> Bounds:
        if not self.high > self.low:
            raise ValueError(f"high: must be > low ({self.low:g}), got {self.high:g}")
        return self


class Samples(_Section):
    """Points drawn at random (``random``) or by Latin hypercube (``lhs``), seeded.

    Axes are dotted paths, or ``start.x``, ``start.y``, ``start.theta`` for the start axis
    (of ``follower``: default, that of ``axes.start``, else the first follower).
    """

    method: Literal["random", "lhs"]
    n: Annotated[PositiveCount, _at_most(MAX_SAMPLES, "samples")]
    seed: Seed = 0
    axes: dict[str, Bounds]
    follower: str | None = None

    @model_validator(mode="after")
    def _some_axes(self) -> Samples:
        if not self.axes:
            raise ValueError("axes: name at least one axis to sample")
        return self


class Study(_Section):
    """A validated study (see the module's docstring for the format).

    Attributes:
        name: Study name; the results go to ``results/<name>/``.
        description: One line on what it shows.
        base: The base scenario: a registered name or a path relative to the study file.
        controllers: Controllers to run each cell with, ``mpc`` and/or ``fl``.
        duration: Simulated time (s) of every cell, in place of the base scenario's.
        axes: Grids by dotted path (``Grid``), and the ``start`` axis (``StartAxis``).
        samples: Sampled axes, crossed with the grid.
        batch_seconds: Target run time of one task (s); cells are batched to about this.
    """

    name: Annotated[str, AfterValidator(_study_name)]
    description: str = ""
    base: str
    controllers: tuple[Literal["mpc", "fl"], ...] = ("mpc",)
    duration: (
        Annotated[float, BeforeValidator(_number), AfterValidator(_positive_seconds)] | None
    ) = None
    axes: dict[str, Grid | StartAxis] = Field(default_factory=dict)
    samples: Samples | None = None
    batch_seconds: Annotated[float, BeforeValidator(_number), AfterValidator(_positive_seconds)] = (
        1.0
    )

    def grid_columns(self) -> list[str]:
        """The table's axis columns of the grid, in the order written."""
        cols: list[str] = []
        for key in self.axes:
            cols.extend(START_COLUMNS if key == START_AXIS else [key])
        return cols

    def sample_columns(self) -> list[str]:
        """The table's axis columns of the samples, in the order written."""
        if self.samples is None:
            return []
        return [START_SAMPLE_KEYS.get(k, k) for k in self.samples.axes]

    def axis_columns(self) -> list[str]:
        """Every axis column of the table: the grid's, then the samples'."""
        return [*self.grid_columns(), *self.sample_columns()]

    def grid_sizes(self) -> list[int]:
        """The number of values of each grid column, in the order of :meth:`grid_columns`."""
        sizes: list[int] = []
        for spec in self.axes.values():
            if isinstance(spec, StartAxis):
                rel = spec.relative
                sizes.extend([rel.x.size(), rel.y.size(), rel.theta.size()])
            else:
                sizes.append(spec.size())
        return sizes

    def cell_count(self) -> int:
        """The number of cells: grid points times samples (counted, not made)."""
        return math.prod(self.grid_sizes()) * (self.samples.n if self.samples else 1)

    def start_follower(self) -> str | None:
        """The follower the start axis moves (``None``: the first one)."""
        spec = self.axes.get(START_AXIS)
        if isinstance(spec, StartAxis) and spec.follower is not None:
            return spec.follower
        return self.samples.follower if self.samples is not None else None


# --------------------------------------------------------------------------- checks
def _size_problems(study: Study) -> list[tuple[str, str]]:
    """A study of more than :data:`MAX_CELLS` cells, found from the axes' sizes alone."""
    sizes = study.grid_sizes()
    grid = math.prod(sizes)
    if grid > MAX_CELLS:
        shown = " x ".join(str(n) for n in sizes)
        return [("axes", f"{grid} cells ({shown}), at most {MAX_CELLS}")]
    if study.samples is not None and grid * study.samples.n > MAX_CELLS:
        n = study.samples.n
        return [
            (
                "samples.n",
                f"{grid * n} cells ({grid} grid points x {n} samples), at most {MAX_CELLS}",
            )
        ]
    return []


#: What the start axis (and the samples' start components) set: a follower's pose.
_START_TOKENS: tuple[str | int, ...] = ("followers", -1, "pose")


def _tokens(path: str) -> tuple[str | int, ...]:
    """``mpc.P[0]`` as ``("mpc", "P", 0)``; the start axis as a follower's pose (-1: any)."""
    if path == START_AXIS or path in START_SAMPLE_KEYS:
        return _START_TOKENS
    return tuple(path_tokens(path))


def _covers(a: tuple[str | int, ...], b: tuple[str | int, ...]) -> bool:
    """Whether setting path ``a`` sets (some of) what path ``b`` sets: one leads the other."""
    n = min(len(a), len(b))
    return all(x == y or -1 in (x, y) for x, y in zip(a[:n], b[:n], strict=True))


def _overlap_problems(study: Study) -> list[tuple[str, str]]:
    """Two axes that set the same value: one would overwrite the other, unseen in the table.

    ``mpc.P`` and ``mpc.P[0]`` overlap, and so do the start axis (or the samples' start
    components) and a ``followers[i].pose`` axis; the start components among themselves do
    not (each sets one part of the pose).
    """
    keys = [(f"axes.{k}", k) for k in study.axes]
    if study.samples is not None:
        keys += [(f"samples.axes.{k}", k) for k in study.samples.axes]
    # a malformed path is refused by itself (_cross_problems), not once more here
    keys = [(f, k) for f, k in keys if k == START_AXIS or k in START_SAMPLE_KEYS or _PATH.match(k)]
    problems = []
    for i, (field_a, a) in enumerate(keys):
        for field_b, b in keys[:i]:
            both_start = _tokens(a) == _tokens(b) == _START_TOKENS and a != b
            if a == b or both_start:
                continue  # the same key twice is refused elsewhere; start parts combine
            if _covers(_tokens(a), _tokens(b)):
                problems.append(
                    (
                        field_a,
                        f"sets what {field_b} sets (one would overwrite the other, and the "
                        "table would list values that never ran); keep one of them",
                    )
                )
    return problems


def _cross_problems(study: Study) -> list[tuple[str, str]]:
    """Problems between sections: paths, the start axis, sampled and gridded axes."""
    problems: list[tuple[str, str]] = []
    for key, spec in study.axes.items():
        if key == START_AXIS:
            if not isinstance(spec, StartAxis):
                problems.append((f"axes.{key}", "the start axis takes relative: {x, y, theta}"))
        elif isinstance(spec, StartAxis) or not _PATH.match(key):
            problems.append(
                (f"axes.{key!r}", "expected a dotted path such as mpc.horizon or followers[0].pose")
            )
    if study.samples is not None:
        grid = set(study.grid_columns())
        for key in study.samples.axes:
            column = START_SAMPLE_KEYS.get(key, key)
            if key.startswith("start.") and key not in START_SAMPLE_KEYS:
                close = difflib.get_close_matches(key, list(START_SAMPLE_KEYS), n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                problems.append((f"samples.axes.{key!r}", f"unknown start component{hint}"))
            elif key not in START_SAMPLE_KEYS and not _PATH.match(key):
                problems.append((f"samples.axes.{key!r}", "expected a dotted path"))
            if column in grid:
                problems.append((f"samples.axes.{key!r}", "also an axis of the grid"))
        start_spec = study.axes.get(START_AXIS)
        theirs = study.samples.follower
        if (
            isinstance(start_spec, StartAxis)
            and theirs is not None
            and start_spec.follower not in (None, theirs)
        ):
            problems.append(
                (
                    "samples.follower",
                    f"{theirs!r} differs from axes.start.follower {start_spec.follower!r}",
                )
            )
    problems.extend(_overlap_problems(study))
    if len(set(study.controllers)) != len(study.controllers):
        problems.append(("controllers", "a controller is listed twice"))
    if not study.controllers:
        problems.append(("controllers", "name at least one controller: mpc, fl"))
    problems.extend(_size_problems(study))
    return problems


# --------------------------------------------------------------------------- errors
def _unwrap(tp: Any) -> list[Any]:
    """The types a field's annotation may hold (through Optional, Annotated, unions)."""
    origin = get_origin(tp)
    if origin is Annotated:
        return _unwrap(get_args(tp)[0])
    if origin is None:
        return [tp]
    if origin in (dict, list, tuple):
        return [tp]
    out: list[Any] = []
    for arg in get_args(tp):
        out.extend(_unwrap(arg))
    return out


def _step(tp: Any, elem: str | int) -> Any:
    """The type found one location element below ``tp`` (a model, dict or list), or None."""
    for t in _unwrap(tp):
        origin = get_origin(t)
        if isinstance(t, type) and issubclass(t, BaseModel) and isinstance(elem, str):
            field = t.model_fields.get(elem)
            if field is not None:
                return field.annotation
        elif origin is dict:
            return get_args(t)[1]
        elif origin in (list, tuple) and isinstance(elem, int):
            return get_args(t)[0]
    return None


def _models(tp: Any) -> list[type[BaseModel]]:
    return [t for t in _unwrap(tp) if isinstance(t, type) and issubclass(t, BaseModel)]


def _dotted(loc: tuple[str | int, ...]) -> str:
    text = ""
    for elem in loc:
        if isinstance(elem, int):
            text += f"[{elem}]"
        elif re.match(r"^[\w-]+$", elem):
            text = f"{text}.{elem}" if text else elem
        else:
            text = f"{text}.{elem!r}" if text else repr(elem)
    return text


def _clean_loc(loc: tuple[str | int, ...]) -> tuple[str | int, ...]:
    """Drop pydantic's union-member and validator names from a location."""
    return tuple(
        e
        for e in loc
        if not (isinstance(e, str) and (e.startswith("function-") or e in ("Grid", "StartAxis")))
    )


def _problem(
    err: Mapping[str, Any], root: type[BaseModel] = BaseModel, prefix: str = ""
) -> tuple[str, str]:
    """One pydantic error as ``(dotted field, message)``; ``root`` is the model validated."""
    loc = _clean_loc(tuple(err.get("loc", ())))
    kind = err["type"]
    inner = _dotted(loc)
    field = (f"{prefix}.{inner}" if inner else prefix) if prefix else (inner or "study")
    if kind == "extra_forbidden":
        tp: Any = root
        for elem in loc[:-1]:
            tp = _step(tp, elem)
        allowed = sorted({k for m in _models(tp) for k in m.model_fields})
        key = str(loc[-1]) if loc else "?"
        close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ";"
        return field, f"unknown key {key!r}{hint} allowed: {', '.join(allowed)}"
    if kind == "missing":
        return field, "missing required key"
    if kind == "literal_error":
        expected = err.get("ctx", {}).get("expected", "")
        return field, f"unknown value {err.get('input')!r} (choose one of {expected})"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return field, f"expected a mapping of keys to values, got {err.get('input')!r}"
    plain = type_message(kind, err.get("input"))
    if plain is not None:
        return field, plain
    message = str(err.get("msg", kind))
    for lead in ("Value error, ", "Assertion failed, "):
        message = message.removeprefix(lead)
    return field, message


def _problems(
    exc: ValidationError, root: type[BaseModel], prefix: str = ""
) -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    for err in exc.errors(include_url=False):
        p = _problem(err, root, prefix)
        if p not in out:
            out.append(p)
    return out


def _axis(key: object, spec: object) -> tuple[Grid | StartAxis | None, list[tuple[str, str]]]:
    """One axis validated as its kind (by its key), or its problems."""
    name = str(key)
    prefix = f"axes.{name}" if re.match(r"^[\w-]+$", name) else f"axes.{name!r}"
    model: type[Grid] | type[StartAxis] = StartAxis if key == START_AXIS else Grid
    try:
        return model.model_validate(spec), []
    except ValidationError as exc:
        return None, _problems(exc, model, prefix)


def validate_study(doc: object, *, name: str, source: str | None = None) -> Study:
    """Validate a study document (the parsed YAML mapping).

    Args:
        doc: The document.
        name: The study's name when the document gives none (the file's stem).
        source: Where it came from, for messages.

    Returns:
        The study.

    Raises:
        StudyError: Listing every problem found.
    """
    if not isinstance(doc, Mapping):
        raise StudyError([("study", f"expected a mapping of keys to values, got {doc!r}")], source)
    data = dict(doc)
    data.setdefault("name", name)
    problems: list[tuple[str, str]] = []
    axes = data.get("axes")
    if isinstance(axes, Mapping):
        typed: dict[Any, Any] = {}
        for key, spec in axes.items():
            axis, found = _axis(key, spec)
            problems.extend(found)
            typed[key] = axis
        data["axes"] = {} if problems else typed
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        problems.extend(p for p in _problems(exc, Study) if p not in problems)
    if problems:
        raise StudyError(problems, source)
    problems = _cross_problems(study)
    if problems:
        raise StudyError(problems, source)
    return study


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Raises:
        StudyError: The file is missing, is not YAML, or fails validation.
    """
    p = Path(path)
    source = str(p)
    try:
        text = read_text_limited(p, MAX_FILE_BYTES)
    except FileTooLarge:
        limit = MAX_FILE_BYTES // 1_000_000
        raise StudyError(
            [("study", f"the file holds more than {limit} MB; a study file holds a few kB")],
            source,
        ) from None
    except IsADirectoryError:
        raise StudyError([("study", "is a folder, expected a YAML file")], source) from None
    except OSError as exc:
        raise StudyError(
            [("study", f"cannot read the file: {exc.strerror or exc}")], source
        ) from None
    except UnicodeDecodeError as exc:
        raise StudyError(
            [("study", f"not UTF-8 text (byte {exc.start}): is it a YAML file?")], source
        ) from None
    try:
        doc = strict_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise StudyError([("study", f"not valid YAML{where}: {problem}")], source) from None
    except RecursionError:
        raise StudyError([("study", "not valid YAML: nested too deeply")], source) from None
    return validate_study(doc, name=p.stem if _NAME.match(p.stem) else "study", source=source)
