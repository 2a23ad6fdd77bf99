"""Parameter sweeps: one learning session per point of a grid over paths into a session body.

A sweep spec is ``{"base": <session body>, "axes": [{"path", "values" | "logspace" |
"linspace"}, ...], "seed"?}``. Each axis names a number inside the base body by a dotted
path (``"eta"``, ``"weights.W_P.1"``, ``"scenario.disturbance.amplitude.0"``); the grid is
the Cartesian product of the axes (the last axis varies fastest). Every point is the base
body with those numbers set, run with :func:`pidlab.core.jobs.prepare_session` exactly as a
single session would be, so a point's row equals that session's result bit for bit.

:func:`plan` validates everything and runs nothing; :func:`run_points` runs a batch of
points (the unit of work a Dask task carries); :func:`run_sweep` runs them all in this
process.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pidlab.contract.limits import MAX_SWEEP_AXES, MAX_SWEEP_POINTS
from pidlab.core import jobs
from pidlab.core.errors import ParameterError, PidlabError

#: The most grid points one sweep may have (``contract.limits``).
MAX_POINTS = MAX_SWEEP_POINTS
#: The most axes one sweep may have.
MAX_AXES = MAX_SWEEP_AXES
#: Per-axis values are each checked by preparing a session; past this many only the extremes are.
CHECK_EACH_VALUE = 64

Path = tuple[str | int, ...]


@dataclass(frozen=True)
class Axis:
    """One swept number: where it is in the body and the values it takes."""

    path: str
    parts: Path
    values: tuple[float | int, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "values": list(self.values)}


@dataclass(frozen=True)
class Point:
    """One grid point: its index (row-major over the axes), its coordinates, its body."""

    index: int
    coords: tuple[float | int, ...]
    body: dict[str, Any]


class SweepPlan:
    """A validated sweep: the base body, its filled-in request, the axes; runs nothing."""

    def __init__(self, base: dict[str, Any], run: jobs.SessionRun, axes: list[Axis],
                 seed: int | None) -> None:
        self.base = base
        self.plant = run.plant
        request = run.request
        self.request = request
        self.axes = axes
        self.seed = seed
        self.shape = tuple(len(a.values) for a in axes)
        self.n_points = math.prod(self.shape)

    def point(self, index: int) -> Point:
        """The ``index``-th point (row-major: the last axis varies fastest)."""
        if not 0 <= index < self.n_points:
            raise IndexError(index)
        coords = []
        rest = index
        for size, axis in zip(reversed(self.shape), reversed(self.axes), strict=True):
            rest, k = divmod(rest, size)
            coords.append(axis.values[k])
        coords.reverse()
        body = copy.deepcopy(self.base)
        for axis, value in zip(self.axes, coords, strict=True):
            _set(body, self.request, axis.parts, value)
        return Point(index, tuple(coords), body)

    def points(self, indices: Sequence[int] | None = None) -> Iterator[Point]:
        for i in range(self.n_points) if indices is None else indices:
            yield self.point(i)

    def to_dict(self) -> dict[str, Any]:
        """The spec as it will run (for the sweep document)."""
        return {"base": self.base, "axes": [a.to_dict() for a in self.axes], "seed": self.seed,
                "shape": list(self.shape), "n_points": self.n_points}


# -- paths -----------------------------------------------------------------------------
def _parse_path(raw: Any) -> Path:
    if not isinstance(raw, str) or not raw.strip():
        raise ParameterError("path must be a dotted path into the session body, e.g. 'eta' or "
                             "'weights.W_P.1'", ("path",))
    parts: list[str | int] = []
    for part in raw.strip().split("."):
        if part == "":
            raise ParameterError(f"path {raw!r} has an empty segment", ("path",))
        parts.append(int(part) if part.isdigit() else part)
    return tuple(parts)


def _lookup(doc: Any, parts: Path, raw: str) -> Any:
    """The value at ``parts`` in the filled-in request, or a located error saying why not."""
    node = doc
    for depth, part in enumerate(parts):
        here = ".".join(str(p) for p in parts[: depth + 1])
        if isinstance(node, dict) and isinstance(part, str) and part in node:
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int):
            if part >= len(node):
                raise ParameterError(f"path {raw!r}: {here} is past the end (it has {len(node)} "
                                     "entries)", ("path",))
            node = node[part]
        elif isinstance(node, dict):
            known = ", ".join(sorted(str(k) for k in node)) or "none"
            raise ParameterError(f"path {raw!r}: unknown field {here!r} (fields here: {known})",
                                 ("path",))
        else:
            raise ParameterError(f"path {raw!r}: {'.'.join(map(str, parts[:depth])) or 'the body'}"
                                 " is not an object or a list", ("path",))
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        what = "a list" if isinstance(node, list) else type(node).__name__
        raise ParameterError(f"path {raw!r} leads to {what}, not a number: name one entry "
                             "(e.g. 'weights.W_P.1')", ("path",))
    return node


def _set(body: dict[str, Any], request: dict[str, Any], parts: Path, value: Any) -> None:
    """Set ``parts`` in ``body`` to ``value``; a container the body omits is copied from
    the filled-in request first (the plant's defaults), so ``weights.W_P.1`` on a body
    without weights sets one entry of the default W_P."""
    node: Any = body
    filled: Any = request
    for part in parts[:-1]:
        filled = filled[part]
        missing = (node.get(part) is None) if isinstance(node, dict) else False
        if missing:
            node[part] = copy.deepcopy(filled)
        node = node[part]
    node[parts[-1]] = value


# -- axes ------------------------------------------------------------------------------
def _finite_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _axis_values(raw: dict[str, Any], current: Any) -> tuple[float | int, ...]:
    given = [k for k in ("values", "logspace", "linspace") if k in raw]
    if len(given) != 1:
        raise ParameterError("an axis needs exactly one of values, logspace [lo, hi, n] or "
                             "linspace [lo, hi, n]", ("values",))
    kind = given[0]
    spec = raw[kind]
    if kind == "values":
        if not isinstance(spec, list):
            raise ParameterError("values must be a list of numbers", ("values",))
        if not spec:
            raise ParameterError("values is empty: an axis needs at least one value", ("values",))
        for j, v in enumerate(spec):
            if not _finite_number(v):
                raise ParameterError("values must be finite numbers", ("values", j))
        if isinstance(current, int):
            return tuple(spec)
        return tuple(float(v) for v in spec)
    if (not isinstance(spec, list) or len(spec) != 3 or not all(map(_finite_number, spec[:2]))
            or isinstance(spec[2], bool) or not isinstance(spec[2], int)):
        raise ParameterError(f"{kind} must be [lo, hi, n] with finite lo, hi and a whole n", (kind,))
    lo, hi, n = spec
    if n < 1:
        raise ParameterError(f"{kind} n must be at least 1: an axis needs a value", (kind, 2))
    if n > MAX_POINTS:
        raise ParameterError(f"{kind} n may be at most {MAX_POINTS}", (kind, 2))
    if kind == "logspace":
        if lo <= 0 or hi <= 0:
            raise ParameterError("logspace lo and hi are the values themselves and must be "
                                 "positive", (kind,))
        arr = np.logspace(math.log10(lo), math.log10(hi), n)
        arr[0], arr[-1] = lo, hi  # exactly the ends asked for
    else:
        arr = np.linspace(lo, hi, n)
    if not np.isfinite(arr).all():
        raise ParameterError(f"{kind} produced non-finite values", (kind,))
    return tuple(float(v) for v in arr)


def plan(spec: dict[str, Any]) -> SweepPlan:
    """Validate a sweep spec (``kind`` is ignored) and return its plan, running nothing.

    Raises
    ------
    PidlabError
        Located in the spec: ``("base", ...)`` for the session body,
        ``("axes", i, "path")`` / ``("axes", i, "values")`` for an axis, ``("axes",)``
        for too many points.
    """
    if not isinstance(spec, dict):
        raise ParameterError("the sweep must be a JSON object with base and axes", ())
    unknown = set(spec) - {"kind", "base", "axes", "seed"}
    if unknown:
        name = sorted(unknown)[0]
        raise ParameterError(f"unknown sweep field {name!r}; use base, axes, seed", (name,))
    base = spec.get("base")
    if not isinstance(base, dict):
        raise ParameterError("base must be a session body (an object with plant, ...)", ("base",))
    seed = spec.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ParameterError("seed must be a non-negative integer", ("seed",))
    base = copy.deepcopy(base)
    if seed is not None:  # the scenario seed of every point whose base does not set one
        scenario = base.get("scenario")
        if scenario is None:
            base["scenario"] = {"seed": seed}
        elif isinstance(scenario, dict) and scenario.get("seed") is None:
            scenario["seed"] = seed
    try:
        base_run = jobs.prepare_session(base)
    except PidlabError as err:
        raise err.at("base") from None
    request = base_run.request
    raw_axes = spec.get("axes")
    if not isinstance(raw_axes, list) or not raw_axes:
        raise ParameterError("axes must be a non-empty list of {path, values} objects", ("axes",))
    if len(raw_axes) > MAX_AXES:
        raise ParameterError(f"at most {MAX_AXES} axes", ("axes",))
    axes: list[Axis] = []
    seen: set[Path] = set()
    for i, raw in enumerate(raw_axes):
        try:
            axes.append(_axis(raw, request, seen))
        except PidlabError as err:
            raise err.at("axes", i) from None
    n_points = math.prod(len(a.values) for a in axes)
    if n_points > MAX_POINTS:
        sizes = " × ".join(f"{len(a.values)} ({a.path})" for a in axes)
        raise ParameterError(f"the grid has {sizes} = {n_points} points; at most {MAX_POINTS}",
                             ("axes",))
    result = SweepPlan(base, base_run, axes, seed)
    _check_values(result)
    return result


def _axis(raw: Any, request: dict[str, Any], seen: set[Path]) -> Axis:
    if not isinstance(raw, dict):
        raise ParameterError("an axis must be an object {path, values}", ())
    unknown = set(raw) - {"path", "values", "logspace", "linspace"}
    if unknown:
        name = sorted(unknown)[0]
        raise ParameterError(f"unknown axis field {name!r}", (name,))
    parts = _parse_path(raw.get("path"))
    if parts[0] == "plant":
        raise ParameterError("the plant cannot be swept here (a sweep is over one plant)", ("path",))
    current = _lookup(request, parts, raw["path"])
    if parts in seen:
        raise ParameterError(f"path {raw['path']!r} is swept by two axes", ("path",))
    seen.add(parts)
    return Axis(".".join(map(str, parts)), parts, _axis_values(raw, current))


def _check_values(sweep: SweepPlan) -> None:
    """Prepare (not run) the base with each axis value alone, so a bad value is a 422 that
    names it rather than a grid of failed points."""
    for i, axis in enumerate(sweep.axes):
        picks = range(len(axis.values))
        if len(axis.values) > CHECK_EACH_VALUE:
            lo = min(picks, key=lambda k: axis.values[k])
            hi = max(picks, key=lambda k: axis.values[k])
            picks = sorted({0, lo, hi, len(axis.values) - 1})  # type: ignore[assignment]
        for j in picks:
            body = copy.deepcopy(sweep.base)
            _set(body, sweep.request, axis.parts, axis.values[j])
            try:
                jobs.prepare_session(body)
            except PidlabError as err:
                field = "/".join(map(str, err.loc)) or "body"
                raise ParameterError(f"axis {axis.path} = {axis.values[j]!r} is refused: "
                                     f"{err.msg} ({field})", ("axes", i, "values", j)) from None


# -- running ---------------------------------------------------------------------------
def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def run_point(body: dict[str, Any]) -> dict[str, Any]:
    """Run one session body to its end; the row fields of the sweep table."""
    run = jobs.prepare_session(body)
    n = 0
    for _ in run:
        n += 1
    # the learned side only: a row reports no baseline (run.outcome() would also design,
    # run and judge it, about a sixth of a point's time)
    pid = run.learned_side()
    best = run.learner.best_episode
    status = str(run.status)
    return {
        "status": status,
        "reason": run.reason,
        "episodes": n,
        "best_episode": best or None,
        "best_cost": _finite_or_none(run.learner.best_cost) if best else None,
        "diverged_at": n + 1 if status == "diverged" else None,
        "iae": _finite_or_none(list(pid.get("iae", []))),
        "max_abs_u": _finite_or_none(list(pid.get("max_abs_u", []))),
        "stable": bool(pid.get("stable", False)),
        "spectral_radius": _finite_or_none(float(run.convergence["spectral_radius"])),
        "eta_max": _finite_or_none(float(run.convergence["eta_max"])),
        "gains": {k: np.asarray(v, dtype=float).tolist() for k, v in run.best_gains().items()},
    }


def run_points(points: Sequence[tuple[int, Sequence[Any], dict[str, Any]]]) -> list[dict[str, Any]]:
    """Run a batch of ``(index, coords, body)`` points: one row each, in order.

    A point that fails (which :func:`plan` makes unlikely) is a row with status
    ``"failed"``; it does not take the batch down. This is the function Dask tasks run.
    """
    rows = []
    for index, coords, body in points:
        try:
            row = run_point(body)
        except PidlabError as err:
            row = {"status": "failed", "reason": f"{'.'.join(map(str, err.loc))}: {err.msg}"}
        rows.append({"index": index, "coords": list(coords), **row})
    return rows


def batch_specs(sweep: SweepPlan, indices: Sequence[int]) -> list[tuple[int, list[Any], dict[str, Any]]]:
    """The ``(index, coords, body)`` tuples of some points (what is sent to a worker)."""
    return [(p.index, list(p.coords), p.body) for p in sweep.points(indices)]


def columns(sweep: SweepPlan) -> list[str]:
    """Column names of the flat (CSV) table."""
    return columns_of([a.path for a in sweep.axes], [s.name for s in sweep.plant.outputs],
                      [s.name for s in sweep.plant.inputs])


def columns_of(axes: Sequence[str], outputs: Sequence[str], inputs: Sequence[str]) -> list[str]:
    """Column names of the flat table of a sweep over ``axes`` (paths) of a plant."""
    p, q = len(inputs), len(outputs)
    cols = ["index", *axes, "status", "episodes", "best_episode",
            "best_cost", "diverged_at", "stable", "spectral_radius", "eta_max"]
    cols += [f"iae[{name}]" for name in outputs] + [f"max_abs_u[{name}]" for name in inputs]
    cols += [f"{g}[{i}][{j}]" for g in ("Kp", "Ki", "Kd") for i in range(p) for j in range(q)]
    return cols


def flat_row(sweep: SweepPlan, row: dict[str, Any]) -> list[Any]:
    """One row of the flat table, in :func:`columns` order (``None`` where unknown)."""
    return flat_row_of(sweep.plant.n_inputs, sweep.plant.n_outputs, row)


def flat_row_of(p: int, q: int, row: dict[str, Any]) -> list[Any]:
    """One row of the flat table of a plant with ``p`` inputs and ``q`` outputs."""
    iae = row.get("iae") or [None] * q
    mau = row.get("max_abs_u") or [None] * p
    gains = row.get("gains") or {}
    out = [row["index"], *row["coords"]]
    out += [row.get(k) for k in ("status", "episodes", "best_episode", "best_cost", "diverged_at",
                                 "stable", "spectral_radius", "eta_max")]
    out += list(iae) + list(mau)
    for g in ("Kp", "Ki", "Kd"):
        mat = gains.get(g)
        out += [mat[i][j] if mat else None for i in range(p) for j in range(q)]
    return out


def table_of(doc: dict[str, Any]) -> tuple[list[str], list[list[Any]]]:
    """A sweep document's rows as a flat table (columns, rows), ordered by point."""
    outputs, inputs = doc["outputs"], doc["inputs"]
    cols = columns_of([a["path"] for a in doc["axes"]], outputs, inputs)
    return cols, [flat_row_of(len(inputs), len(outputs), r) for r in doc["rows"]]


def run_sweep(spec: dict[str, Any],
              on_row: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Plan and run a whole sweep in this process (the serial baseline); the document."""
    sweep = plan(spec)
    rows = []
    for point in sweep.points():
        row = run_points([(point.index, point.coords, point.body)])[0]
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return document(sweep, rows, status="finished", reason=None)


def document(sweep: SweepPlan, rows: Sequence[dict[str, Any]], *, status: str,
             reason: str | None) -> dict[str, Any]:
    """The sweep result document (what ``GET /api/sweeps/{id}`` and ``pidlab run`` return)."""
    ordered = sorted(rows, key=lambda r: r["index"])
    return {
        "kind": "sweep",
        "status": status,
        "reason": reason,
        "n_points": sweep.n_points,
        "done": len(ordered),
        "axes": [a.to_dict() for a in sweep.axes],
        "shape": list(sweep.shape),
        "outputs": [sig.name for sig in sweep.plant.outputs],
        "inputs": [sig.name for sig in sweep.plant.inputs],
        "request": sweep.to_dict(),
        "rows": ordered,
    }


def grid_indices(n_points: int, batch: int) -> list[list[int]]:
    """Consecutive index batches covering ``range(n_points)``."""
    it = iter(range(n_points))
    return [list(chunk) for chunk in iter(lambda: list(itertools.islice(it, batch)), [])]
