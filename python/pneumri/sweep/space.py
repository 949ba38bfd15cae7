"""The space of a sweep: grids, :class:`MonteCarlo` specs and their distributions, the
routing of each swept name (plant parameter, controller model parameter, gain or
``simulate()`` argument), and the expansion into one column of values per swept name."""

from __future__ import annotations

import hashlib
import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import _api
from .._api import Reference
from .._core import DscGains, LinePreviewGains, PlantParams
from ..validation import error

#: Names of simulate() arguments that a grid can sweep (strings).
LABEL_ARGS = ("reference", "controller", "plant")
#: Names of simulate() arguments that a grid or a Monte Carlo spec can sweep (numbers).
NUMBER_ARGS = ("observer_init", "duration")
#: Monte Carlo distributions: name -> parameters.
DISTRIBUTIONS = {
    "uniform": "(low, high)",
    "log-uniform": "(low, high), 0 < low",
    "normal": "(mean, std) or (mean, std, low, high) truncated to [low, high]",
}
#: Monte Carlo sampling designs: name -> what it draws.
DESIGNS = {
    "random": "independent pseudo-random samples, one stream per (seed, field)",
    "sobol": "a scrambled Sobol' sequence (scipy.stats.qmc.Sobol); count a power of two",
    "latin-hypercube": "a Latin hypercube (scipy.stats.qmc.LatinHypercube)",
}
#: Prefix of a swept field of the controller's model of the plant (``model.L_l``): it goes
#: to the run's ``simulate(model=...)`` overrides, as plain fields go to ``params``.
MODEL_PREFIX = "model."


def _valid_names() -> str:
    return (
        f"PlantParams fields ({', '.join(PlantParams.fields)}), the same with the "
        f"{MODEL_PREFIX!r} prefix (the controller's model of the plant, e.g. "
        f"{MODEL_PREFIX}L_l), DscGains fields ({', '.join(DscGains.fields)}), "
        f"LinePreviewGains fields ({', '.join(LinePreviewGains.fields)}), or "
        f"{', '.join(LABEL_ARGS + NUMBER_ARGS)}"
    )


def _kind(name: str, where: str) -> str:
    """``"params"``, ``"model"``, ``"gains"``, ``"label"`` or ``"number"``; refuses unknown
    names."""
    if not isinstance(name, str):
        raise error(f"{where} name", name, f"a string: {_valid_names()}")
    if name in PlantParams.fields:
        return "params"
    if name.startswith(MODEL_PREFIX) and name[len(MODEL_PREFIX) :] in PlantParams.fields:
        if "model" not in _api.SIM_KEYS:  # pragma: no cover - a core without simulate(model=)
            raise error(f"{where}.{name}", name, "a name this build's simulate() takes")
        return "model"
    if name in DscGains.fields or name in LinePreviewGains.fields:
        return "gains"
    if name in LABEL_ARGS:
        return "label"
    if name in NUMBER_ARGS:
        return "number"
    raise error(f"{where}.{name}", name, f"a sweepable name: {_valid_names()}")


def _number(name: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise error(name, value, "a real number")
    value = float(value)
    if not math.isfinite(value):
        raise error(name, value, "a finite number")
    return value


# --------------------------------------------------------------------------- Monte Carlo


def _unit_samples(seed: int, name: str, count: int) -> np.ndarray:
    """``count`` numbers in (0, 1), one independent stream per (seed, field name).

    Built from the raw PCG64 words of a SeedSequence (both promised stable by numpy), so
    the samples do not depend on numpy's distribution code, and adding a field to a spec
    leaves the other fields' samples unchanged."""
    key = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")
    bits = np.random.PCG64(np.random.SeedSequence([seed, key])).random_raw(count)
    return ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0**-53


def _design_key(design: str, names: Sequence[str]) -> int:
    h = hashlib.sha256(design.encode())
    for n in names:
        h.update(b"\0" + n.encode())
    return int.from_bytes(h.digest()[:8], "little")


def _qmc_samples(design: str, seed: int, names: Sequence[str], count: int) -> np.ndarray:
    """A ``(count, len(names))`` array in [0, 1) of the quasi-random ``design``: scrambled
    by a generator seeded from ``(seed, design, field names in order)``."""
    try:
        from scipy.stats import qmc
    except ImportError as exc:  # pragma: no cover - scipy is in the sweep and test extras
        raise ImportError(
            f"MonteCarlo(design={design!r}) needs scipy (scipy.stats.qmc): pip install scipy"
        ) from exc
    rng = np.random.default_rng(np.random.SeedSequence([seed, _design_key(design, names)]))
    cls = qmc.Sobol if design == "sobol" else qmc.LatinHypercube
    try:
        engine = cls(len(names), scramble=True, rng=rng)
    except TypeError:  # pragma: no cover - scipy < 1.15 names the generator ``seed``
        engine = cls(len(names), scramble=True, seed=rng)
    if design == "sobol":
        bits = int(getattr(engine, "bits", 30))
        # Scrambled Sobol' points are multiples of 2**-bits (0 included): move each to the
        # middle of its cell, inside (0, 1), keeping every stratum's count.
        return engine.random_base2(int(count).bit_length() - 1) + 2.0 ** -(bits + 1)
    return engine.random(count)


@dataclass(frozen=True)
class MonteCarlo:
    """A Monte Carlo space: ``count`` samples of ``fields``, reproducible by ``seed``.

    ``fields`` maps a sweepable numeric name to a distribution tuple:
    ``("uniform", low, high)``, ``("log-uniform", low, high)`` (``0 < low``: uniform in
    ``log``), ``("normal", mean, std)`` or ``("normal", mean, std, low, high)`` (truncated
    to ``[low, high]`` by inverse CDF, for parameters that must stay in a physical range).
    ``grid`` (optional, a dict of name -> list) runs every sample at every grid point; run
    ``g * count + i`` is sample ``i`` at grid point ``g``.

    ``design`` (:data:`DESIGNS`) chooses how the unit numbers behind the samples are drawn;
    each field maps them through its distribution's inverse CDF, the same map for every
    design:

    - ``"random"`` (default): each field has its own pseudo-random stream derived from
      ``(seed, field name)``: the same seed gives the same samples on every machine,
      another seed other samples, and adding or removing a field leaves the other fields'
      samples as they were.
    - ``"sobol"``: a scrambled Sobol' sequence (``scipy.stats.qmc.Sobol``, Owen-type
      scrambling seeded from ``seed``), one dimension per field in the order of
      ``fields``. ``count`` must be a power of two (2, 4, ..., 2**23; anything else is
      refused with a :class:`pneumri.ParameterError`, as the balance properties that make
      Sobol' worth choosing hold only there): each field's samples then fall exactly one
      in each of ``count`` equal-probability bins, and every pair of fields is balanced in
      the same way on elementary boxes.
    - ``"latin-hypercube"``: a Latin hypercube (``scipy.stats.qmc.LatinHypercube``, any
      ``count``, seeded from ``seed``): each field's samples fall exactly one in each of
      ``count`` equal-probability bins, in an independently shuffled order per field.

    The quasi-random designs need scipy, and their samples depend on the whole spec
    (seed, the field names and their order, count): the same spec gives the same samples
    with the same scipy version, but adding a field changes every field's samples.

    Example::

        pneumri.MonteCarlo(count=500, seed=1, fields={
            "b": ("uniform", 0, 15),
            "F_f": ("log-uniform", 0.5, 5),
            "p_b": ("normal", 3e5, 1e4),
        }, grid={"controller": ["dsc", "no-line-compensation"]})

        pneumri.MonteCarlo(count=256, seed=1, design="sobol", fields={...})
    """

    count: int
    seed: int
    fields: Mapping[str, Sequence[Any]]
    grid: Mapping[str, Sequence[Any]] | None = None
    design: str = "random"

    def __post_init__(self):
        for name in ("count", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise error(f"monte_carlo.{name}", v, "an int >= 0")
        if not 1 <= self.count <= MAX_COUNT:
            raise error("monte_carlo.count", self.count, f"an int in [1, {MAX_COUNT}]")
        if not isinstance(self.design, str) or self.design not in DESIGNS:
            raise error("monte_carlo.design", self.design, f"one of {', '.join(DESIGNS)}")
        if self.design == "sobol" and (self.count < 2 or self.count & (self.count - 1)):
            raise error(
                "monte_carlo.count",
                self.count,
                "a power of two (2, 4, 8, ...) for design='sobol' (its balance properties "
                "hold only there; use design='latin-hypercube' for any count)",
            )
        if not isinstance(self.fields, Mapping) or not self.fields:
            raise error("monte_carlo.fields", self.fields, "a non-empty dict name -> dist")
        fields = {}
        for name, dist in self.fields.items():
            kind = _kind(name, "monte_carlo.fields")
            if kind == "label":
                raise error(f"monte_carlo.fields.{name}", name, "a numeric name (sweep it in grid)")
            fields[name] = _distribution(name, dist)
        object.__setattr__(self, "fields", fields)
        object.__setattr__(self, "count", int(self.count))
        object.__setattr__(self, "seed", int(self.seed))
        if self.grid is not None:
            if not isinstance(self.grid, Mapping):
                raise error("monte_carlo.grid", self.grid, "a dict of name -> list of values")
            both = sorted(set(self.grid) & set(fields))
            if both:
                raise error(f"monte_carlo.grid.{both[0]}", both[0], "a name not in fields")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], grid: Mapping[str, Any] | None = None):
        """From ``{"count": ..., "seed": ..., "fields": {...}[, "grid": {...}][, "design":
        ...]}``."""
        if not isinstance(d, Mapping):
            raise error("monte_carlo", d, "a dict with count, seed and fields")
        unknown = sorted(set(d) - {"count", "seed", "fields", "grid", "design"})
        if unknown:
            raise error(
                f"monte_carlo.{unknown[0]}", unknown[0], "count, seed, fields, grid, design"
            )
        for key in ("count", "seed", "fields"):
            if key not in d:
                raise error(f"monte_carlo.{key}", None, "given")
        if grid is not None and d.get("grid") is not None:
            raise error("grid", grid, "given once (top level or inside monte_carlo)")
        return cls(
            d["count"],
            d["seed"],
            d["fields"],
            grid if grid is not None else d.get("grid"),
            d.get("design", "random"),
        )

    def samples(self) -> dict[str, np.ndarray]:
        """The drawn values: field name -> float64 array of ``count`` samples."""
        if self.design == "random":
            return {
                name: _draw(dist, _unit_samples(self.seed, name, self.count))
                for name, dist in self.fields.items()
            }
        u = _qmc_samples(self.design, self.seed, list(self.fields), self.count)
        return {
            name: _draw(dist, np.ascontiguousarray(u[:, j]))
            for j, (name, dist) in enumerate(self.fields.items())
        }

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain JSON/TOML-able data (the form :meth:`from_dict` reads)."""
        d: dict[str, Any] = {
            "count": self.count,
            "seed": self.seed,
            "fields": {k: list(v) for k, v in self.fields.items()},
        }
        if self.grid is not None:
            d["grid"] = {k: [_describe(v) for v in vs] for k, vs in self.grid.items()}
        if self.design != "random":  # absent for "random": earlier sweeps keep their hash
            d["design"] = self.design
        return d


#: Most samples a Monte Carlo spec may draw (the runs are planned in memory).
MAX_COUNT = 10**7
#: The smallest and largest numbers :func:`_unit_samples` returns (its largest words round
#: to 1.0, which the normal's inverse CDF is never given: see :func:`_draw`).
_U_EXTREMES = np.array([0.5 * 2.0**-53, 1.0])
#: The open interval the normal's inverse CDF is evaluated in.
_P_LOW, _P_HIGH = 2.0**-1074, 1.0 - 2.0**-53


def _draw(dist: tuple, u: np.ndarray) -> np.ndarray:
    """Samples of the distribution tuple ``dist`` at the unit numbers ``u`` (inverse CDF)."""
    kind, *a = dist
    if kind == "uniform":
        x = a[0] + (a[1] - a[0]) * u
    elif kind == "log-uniform":
        lo, hi = math.log(a[0]), math.log(a[1])
        x = np.exp(lo + (hi - lo) * u)
    else:
        nd = statistics.NormalDist(a[0], a[1])
        c0, c1 = (nd.cdf(a[2]), nd.cdf(a[3])) if len(a) == 4 else (0.0, 1.0)
        # Probabilities that round to 0 or 1 are moved just inside (0, 1).
        x = np.array(
            [nd.inv_cdf(min(max(c0 + (c1 - c0) * v, _P_LOW), _P_HIGH)) for v in u.tolist()]
        )
        if len(a) == 4:
            x = np.clip(x, a[2], a[3])
    return np.ascontiguousarray(x, dtype=np.float64)


def _distribution(name: str, dist: Any) -> tuple:
    where = f"monte_carlo.fields.{name}"
    allowed = "; ".join(f"({k!r}, {v[1:-1]})" for k, v in DISTRIBUTIONS.items())
    if isinstance(dist, str) or not isinstance(dist, Sequence) or not dist:
        raise error(where, dist, f"a distribution tuple: {allowed}")
    kind, *args = dist
    if not isinstance(kind, str) or kind not in DISTRIBUTIONS:
        raise error(where, dist, f"a distribution tuple: {allowed}")
    args = [_number(where, v) for v in args]
    if kind in ("uniform", "log-uniform"):
        if len(args) != 2 or not args[0] < args[1]:
            raise error(where, dist, f"({kind!r}, low, high) with low < high")
        if kind == "log-uniform" and not args[0] > 0:
            raise error(where, dist, "('log-uniform', low, high) with 0 < low < high")
    elif len(args) not in (2, 4) or not args[1] > 0 or (len(args) == 4 and not args[2] < args[3]):
        raise error(where, dist, "('normal', mean, std[, low, high]) with std > 0, low < high")
    out = (kind, *args)
    # Every sample lies between the draws at the extreme unit numbers (the maps are
    # monotonic): if those two exist and are finite, so does every sample.
    try:
        ends = _draw(out, _U_EXTREMES)
    except (statistics.StatisticsError, ValueError, OverflowError):
        ends = np.array([np.nan])
    if len(args) == 4:
        nd = statistics.NormalDist(args[0], args[1])
        if not nd.cdf(args[3]) - nd.cdf(args[2]) > 1e-12:
            ends = np.array([np.nan])
    if not np.all(np.isfinite(ends)):
        raise error(
            where,
            dist,
            "a distribution that can be sampled in floating point: finite samples, and for "
            "a truncated normal a window [low, high] holding probability > 1e-12",
        )
    return out


# --------------------------------------------------------------------------- expansion


def _describe(v: Any) -> Any:
    """A JSON-able label of a swept value (references by name or content hash)."""
    if isinstance(v, Reference):
        return v.name if v._arrays is None else f"arrays:{_reference_key(v)[:12]}"
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def _reference_key(ref: Reference) -> str:
    if ref._arrays is None:
        return ref.name
    h = hashlib.sha256(repr(ref._dt).encode())
    for a in ref._arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


@dataclass
class _Plan:
    """The expanded space: per-run swept values, column by column."""

    n: int
    columns: dict[str, list] = field(default_factory=dict)  # name -> per-run values
    kinds: dict[str, str] = field(default_factory=dict)  # name -> _kind(name)
    sample: np.ndarray | None = None
    description: Any = None


def _grid_columns(grid: Mapping[str, Any], where: str) -> tuple[dict, dict, int]:
    if not isinstance(grid, Mapping):
        raise error(where, grid, "a dict of name -> list of values")
    values, kinds = {}, {}
    for name, vs in grid.items():
        kinds[name] = _kind(name, where)
        if isinstance(vs, (str, bytes, Mapping)) or not isinstance(vs, Iterable):
            raise error(f"{where}.{name}", vs, "a list of values (wrap a single value in [])")
        vs = list(vs)
        if not vs:
            raise error(f"{where}.{name}", vs, "a non-empty list of values")
        if kinds[name] in ("params", "model", "gains", "number"):
            vs = [_number(f"{where}.{name}", v) for v in vs]
        elif name == "reference":
            vs = [v if isinstance(v, Reference) else _label(f"{where}.{name}", v) for v in vs]
        else:
            vs = [_label(f"{where}.{name}", v) for v in vs]
        values[name] = vs
    n = math.prod(len(v) for v in values.values())
    return values, kinds, n


def _label(name: str, v: Any) -> str:
    if not isinstance(v, str):
        raise error(name, v, "a name (string)")
    return v


def _product(values: dict[str, list], n: int, repeat: int = 1) -> dict[str, list]:
    """Columns of the cartesian product (last name fastest), each entry repeated."""
    cols, stride = {}, n
    for name, vs in values.items():
        stride //= len(vs)
        idx = (np.arange(n * repeat) // repeat // stride) % len(vs)
        cols[name] = [vs[i] for i in idx.tolist()]
    return cols


def _expand(space: Any) -> _Plan:
    if isinstance(space, Mapping) and ("monte_carlo" in space or "grid" in space):
        unknown = sorted(set(space) - {"monte_carlo", "grid"})
        if unknown:
            raise error(f"space.{unknown[0]}", unknown[0], "only 'grid' and 'monte_carlo'")
        if "monte_carlo" in space:
            space = MonteCarlo.from_dict(space["monte_carlo"], space.get("grid"))
        else:
            space = space["grid"]
    if isinstance(space, MonteCarlo):
        grid = dict(space.grid or {})
        values, kinds, n_grid = _grid_columns(grid, "monte_carlo.grid")
        count = space.count
        plan = _Plan(n=n_grid * count, description={"monte_carlo": space.to_dict()})
        plan.columns = _product(values, n_grid, repeat=count)
        plan.kinds = dict(kinds)
        plan.sample = np.tile(np.arange(count, dtype=np.int64), n_grid)
        for name, x in space.samples().items():
            plan.columns[name] = np.tile(x, n_grid).tolist()
            plan.kinds[name] = _kind(name, "monte_carlo.fields")
        return plan
    if not isinstance(space, Mapping):
        raise error("space", type(space).__name__, "a dict name -> list of values, or a MonteCarlo")
    if not space:
        raise error("space", space, "at least one swept name")
    values, kinds, n = _grid_columns(space, "space")
    plan = _Plan(
        n=n, description={"grid": {k: [_describe(v) for v in vs] for k, vs in values.items()}}
    )
    plan.columns = _product(values, n)
    plan.kinds = kinds
    return plan
