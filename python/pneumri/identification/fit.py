"""The fit: :func:`identify`, the staged multiple-shooting least squares of chosen
``PlantParams`` fields to a log, with its refusals (fields the log does not determine)
and its defaults (:data:`DEFAULT_FIELDS`, :data:`DEFAULT_WEIGHTS`, ...)."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .. import _core
from .._core import ParameterError, PlantParams
from ..validation import (
    boolean,
    error,
    hifi_options,
    integer,
    plant_params_arg,
    real_where,
    worker_count,
)
from .covariance import _Blocks, _check_corr, _pct, _why
from .logs import load_log
from .result import IdentificationResult, ModelInadequacyWarning
from .shooting import DEFAULT_WEIGHTS, _prediction, _Shooter, start_mode

#: Fields :func:`identify` fits by default.
DEFAULT_FIELDS = ("b", "F_f", "d_f", "A_max")


#: Fields of the valve and the line, fitted first from the pressure response (stage 1).
VALVE_LINE_FIELDS = ("A_max", "C_d0", "C_d1", "C_1", "p_r", "L_l", "V_l", "A_l", "D_l", "mu")


#: Fields that may be zero or negative (the others are fitted as positive).
_SIGNED = ("d_f",)


#: Fields that friction and load need motion for.
_MOTION_FIELDS = ("b", "F_f")


#: Speed above which a sample counts as moving for the friction fields, m/s.
MOTION_SPEED = 0.005


#: A channel whose RMS prediction error exceeds this many times its residual scale
#: (``1 / weight``: 10 um, 1 kPa by default, i.e. 5-10x the sensor noise) is reported as
#: not explained by the model.
ADEQUACY_FACTOR = 5.0


def _weights(weights) -> dict[str, float]:
    w = dict(DEFAULT_WEIGHTS)
    if weights is None:
        return w
    if not isinstance(weights, Mapping):
        raise error("weights", weights, "a dict channel -> weight (channels x, p_v, p_a)")
    for k, v in weights.items():
        if k not in w:
            raise error(f"weights.{k}", v, "a channel of x, p_v, p_a")
        v = real_where(
            f"weights.{k}", v, lambda w: w >= 0, "a weight >= 0 (1/m for x, 1/Pa for pressures)"
        )
        w[k] = v
    return w


def _fields(fields) -> tuple[str, ...]:
    known = PlantParams().to_dict()
    if isinstance(fields, str):
        fields = tuple(f.strip() for f in fields.split(",") if f.strip())
    if not isinstance(fields, Sequence) or not fields:
        raise error("fields", fields, "a non-empty list of PlantParams fields")
    out: list[str] = []
    for f in fields:
        if not isinstance(f, str) or f not in known:
            raise error("fields", f, f"PlantParams fields: {', '.join(known)}")
        if f in out:
            raise error("fields", f, "each field once")
        out.append(f)
    if "d_f" in out and "p_b" in out:
        raise error(
            "fields",
            "d_f and p_b",
            "at most one of d_f and p_b (both are a constant force on the piston: "
            "p_b A_b + d_f is all a log determines)",
        )
    return tuple(out)


def identify(
    log: Any,
    *,
    fields: Sequence[str] | str = DEFAULT_FIELDS,
    params: PlantParams | Mapping[str, float] | None = None,
    plant: str = "lumped",
    weights: Mapping[str, float] | None = None,
    window: float = 0.25,
    staged: bool = True,
    max_rel_se: float = 0.1,
    max_corr: float = 0.99,
    check: bool = True,
    workers: int | None = None,
    hifi: Mapping[str, float] | None = None,
    max_nfev: int = 60,
    integrator=None,
    free_start: bool | None = None,
    start: str | float | None = None,
    check_units: bool = True,
) -> IdentificationResult:
    """Fits the ``PlantParams`` ``fields`` of ``plant`` to ``log`` (see :func:`load_log`:
    a DataFrame, dict of arrays or CSV/Parquet path with ``t, u, x, p_v`` and optionally
    ``p_a``), starting from ``params`` (default ``PlantParams()``: also the values of the
    fields not fitted, so give what you know of the rig, e.g. its bore, line and supply).

    **Method: multiple shooting** (the module docstring says why): windows of ``window``
    s, all simulated by one batched call of the Rust core (``_core.open_loop_windows``,
    GIL released, ``workers`` threads, default the cores) from the state measured at
    their starts; the residuals are the predicted minus the logged ``x``, ``p_v`` (and
    ``p_a``) over every window, multiplied by ``weights`` (per channel, default
    :data:`DEFAULT_WEIGHTS`: 1e5 /m and 1e-3 /Pa), minimised by
    ``scipy.optimize.least_squares`` (trust region, at most ``max_nfev`` evaluations per
    stage; fields within a factor 10 of their start, friction from 0, ``d_f`` free). With
    ``free_start=True`` (the default with a measured start) each window's start pressure is corrected by a fitted
    offset (a sparse Jacobian block): the measured start pressure carries the sensor's
    noise, which otherwise drifts the piston within a window and biases ``b``. Only the
    logged ``u`` is replayed, so logs recorded open loop or under any controller work.

    **Where the windows start** (``start``): ``"measured"`` (the default on the lumped
    plant) from the state measured at the window's start (a uniform line at the measured
    ``p_v`` on the high-fidelity plant, which misses the waves in flight); ``"replay"``
    (the default on ``plant="high-fidelity"``, options ``hifi``) from the state of one
    *kinematic replay* of the log: the model's line and chamber driven by the logged ``u``
    with the piston moved along the logged ``x``, every pressure corrected toward the
    logged ``p_v`` with a 50 ms time constant (an observer of the line's state; windows
    start after its first 0.5 s); a number is a kinematic burn-in of that many seconds
    before each window, from a uniform line. ``free_start`` defaults to True with a
    measured start and False with the replay (whose start is not the sensor's).
    docs/identification.md compares them. ``check_units=False`` skips the gauge-pressure
    heuristic (for readings known to be absolute when the load is not known).

    **Staging** (``staged=True``): first the valve and line fields in ``fields``
    (:data:`VALVE_LINE_FIELDS`) from the pressure channels alone, then the others
    (friction, load, mass, dead volume) from all channels with the first stage's values,
    then all together from all channels; the standard errors are those of the last stage.
    When every field is a valve or line field (an open-loop pressure test), the pressure
    channels alone are fitted: the motion such a test makes is set by the friction, which
    is not being fitted.

    **Refusals** (``check=True``), as a :class:`pneumri.ParameterError` (a ValueError)
    naming the field: ``b`` or ``F_f`` when the log has almost no motion (fewer than 2 % of
    its samples faster than 5 mm/s, or motion in one direction only for ``F_f``); any
    field whose residuals do not depend on it; and any field whose relative standard error
    exceeds ``max_rel_se`` (default 10 %), first predicted at the start (residuals at the
    sensor-noise level), then from the fit; any field the fit drove to its bound (a factor
    10 from the start; 0 for friction); and a field whose estimate is correlated beyond
    ``max_corr`` (0.99) with an earlier field's in ``fields`` (``A_max`` and ``L_l``: a
    change of ``L_l`` changes ``V_l`` too, and a pressure response sees ``A_max / V_l``).
    The relative standard error includes the correlation with the other fields. ``d_f``
    and ``p_b`` are refused together (a constant force is all the log sees of either). The
    errors raised after the fit carry the fit as ``.result``.

    Returns an :class:`IdentificationResult`."""
    try:
        from scipy.optimize import least_squares
    except ImportError as exc:
        raise ImportError(
            f"pneumri.identify needs scipy ({exc}): pip install 'pneumri[identify]'"
        ) from None

    staged = boolean("staged", staged)
    check = boolean("check", check)
    data = load_log(log)
    fields = _fields(fields)
    params = plant_params_arg("params", params) or PlantParams()
    # The gauge heuristic compares the log's median pressure with the force balance of
    # ``params``: a caller whose readings are known to be absolute (``commission`` guards
    # them against the supply range) and whose load is not known turns it off.
    check_units = boolean("check_units", check_units)
    if check and check_units:
        _check_gauge(data, params)
    if not isinstance(plant, str) or plant not in _core.PLANT_NAMES:
        raise error("plant", plant, f"one of {', '.join(_core.PLANT_NAMES)}")
    w = _weights(weights)
    window = real_where(
        "window", window, lambda v: 0.01 <= v <= 10, "a window length in [0.01, 10] s"
    )
    max_rel_se = real_where("max_rel_se", max_rel_se, lambda v: v > 0, "a fraction > 0")
    max_corr = real_where("max_corr", max_corr, lambda v: 0 < v <= 1, "a correlation in (0, 1]")
    max_nfev = integer("max_nfev", max_nfev, 1, 100_000)
    workers = worker_count(workers)
    hifi_d = hifi_options(hifi)
    if plant != "high-fidelity" and hifi_d is not None:
        raise error("hifi", hifi, "None with plant = lumped")
    mode = start_mode(start, plant)
    # A measured start carries the sensor's noise (fitted offsets take it); the replay's
    # start is the model's own, corrected by the logged p_v.
    free_start = mode == "measured" if free_start is None else boolean("free_start", free_start)
    sh = _Shooter(data, window, plant, hifi_d, w, workers, integrator, mode)
    defaults = PlantParams().to_dict()
    start = params.to_dict()
    scale = {
        f: max(abs(start[f]), abs(defaults[f]) if f in _SIGNED else 0.0) or 1.0 for f in fields
    }
    typical = {f: max(abs(start[f]), abs(defaults[f])) for f in fields}

    if check:
        _check_motion(fields, sh)

    nw = len(sh.starts)
    #: The free start pressure of each window is fitted in kPa.
    off_unit = 1e3

    def to_params(z, names, base):
        return base.replace(**{f: float(zi) * scale[f] for f, zi in zip(names, z)})

    def bounds(names):
        # Within a factor 10 of the start (friction from 0): far beyond any rig's
        # uncertainty about its own parts, and it keeps the replays finite.
        lo, hi = [], []
        for f in names:
            if f in _SIGNED:
                lo.append(-np.inf)
                hi.append(np.inf)
            elif f in _MOTION_FIELDS:
                lo.append(0.0)
                hi.append(10.0 * typical[f] / scale[f])
            else:
                lo.append(0.1 * start[f] / scale[f])
                hi.append(10.0 * start[f] / scale[f])
        return lo + [-np.inf] * (nw if free_start else 0), hi + [np.inf] * (nw if free_start else 0)

    def split(z, names):
        g = len(names)
        offs = z[g:] * off_unit if free_start else None
        return z[:g], offs

    def fit(names, channels, base, offsets):
        def fun(z):
            zg, offs = split(z, names)
            try:
                p = to_params(zg, names, base)
            except ParameterError:
                # A combination PlantParams refuses (e.g. a discharge coefficient <= 0):
                # a large, finite residual, so the trust region shrinks away from it.
                return np.full(sh.size(channels), 1e4)
            return sh.residual(p, channels, offs)

        z0 = np.array([getattr(base, f) / scale[f] for f in names])
        lo, hi = bounds(names)
        g = len(names)
        z0 = np.clip(z0, np.array(lo[:g]) + 1e-9, np.array(hi[:g]) - 1e-9)
        if free_start:
            z0 = np.concatenate([z0, offsets / off_unit])
        r = least_squares(
            fun,
            z0,
            bounds=(lo, hi),
            diff_step=1e-3,
            method="trf",
            max_nfev=max_nfev,
            jac_sparsity=sh.sparsity(len(names), channels) if free_start else None,
        )
        zg, offs = split(r.x, names)
        return r, to_params(zg, names, base), (offs if free_start else offsets)

    def jacobian(names, base, channels, offsets) -> tuple[_Blocks, np.ndarray]:
        """The Jacobian in (fields, window offsets) by forward differences, in blocks:
        one column per field, and the offsets' derivative row by row (all offsets moved
        at once: each moves only its own window); and the residual at ``base``."""
        z0 = np.array([getattr(base, f) / scale[f] for f in names])
        r0 = sh.residual(base, channels, offsets)
        cols = []
        for i in range(len(names)):
            z = z0.copy()
            h = 1e-3 * max(1.0, abs(z[i]))
            z[i] += h
            cols.append((sh.residual(to_params(z, names, base), channels, offsets) - r0) / h)
        d = None
        if free_start:
            h = 1e-3
            d = (sh.residual(base, channels, offsets + h * off_unit) - r0) / h
        return _Blocks(np.column_stack(cols), d, sh.labels(channels), nw), r0

    all_channels = tuple(sh.channels)
    vl = [f for f in fields if f in VALVE_LINE_FIELDS]
    other = [f for f in fields if f not in VALVE_LINE_FIELDS]
    final_channels = ("p_v", "p_a") if staged and not other else all_channels
    offsets = np.zeros(nw)
    if check:
        blocks0, r_start = jacobian(list(fields), params, final_channels, offsets)
        JtJ0 = blocks0.JtJ
        cov0 = blocks0.cov(1.0)
        se0 = np.sqrt(np.where(np.isfinite(np.diag(cov0)), np.abs(np.diag(cov0)), np.inf))
        for i, f in enumerate(fields):
            if not JtJ0[i, i] > 0:
                raise error(
                    f,
                    start[f],
                    "a field the log determines: the log's predictions do not depend on it",
                )
        # The start's linearization says what the log determines only where the start
        # explains the log (its residuals within ADEQUACY_FACTOR of their scale): far
        # from the data (a rig's friction 5x the start's, say) its sensitivities are those
        # of a different motion, and the check after the fit decides.
        near = bool(np.sqrt(np.mean(r_start**2)) <= ADEQUACY_FACTOR)
        for i, f in enumerate(fields if near else ()):
            _check_corr(f, i, list(fields), cov0, max_corr, start[f], None)
        for i, f in enumerate(fields if near else ()):
            rel = se0[i] * scale[f] / typical[f]
            if not rel <= max_rel_se:
                raise error(
                    f,
                    start[f],
                    "a field the log determines: even at the sensor-noise level its "
                    f"relative standard error would be {_pct(rel)} (limit "
                    f"{max_rel_se * 100:g} %): " + _why(f, JtJ0, i, list(fields)),
                )

    stages: list[dict[str, Any]] = []
    current = params
    plan: list[tuple[list[str], tuple[str, ...]]] = []
    if staged and vl and other:
        plan += [(vl, ("p_v", "p_a")), (other, all_channels)]
    if staged and not other:
        # Valve and line only: the pressure channels alone (an open-loop pressure test's
        # motion to the stop is friction's business, which is not being fitted).
        plan.append((list(fields), ("p_v", "p_a")))
    else:
        plan.append((list(fields), all_channels))
    for names, channels in plan:
        r, current, offsets = fit(names, channels, current, offsets)
        stages.append(
            {
                "fields": names,
                "channels": [c for c in channels if c in sh.channels],
                "nfev": int(r.nfev),
                "cost": float(r.cost),
                "status": int(r.status),
            }
        )
    n_p = len(fields) + (nw if free_start else 0)
    s2 = 2 * r.cost / max(r.fun.size - n_p, 1)
    blocks = _final_blocks(r.jac, len(fields), free_start, sh, stages[-1]["channels"], nw)
    JtJ = blocks.JtJ
    cov = blocks.cluster_cov(r.fun, s2)
    se_z = np.sqrt(np.where(np.isfinite(np.diag(cov)), np.abs(np.diag(cov)), np.inf))
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    with np.errstate(invalid="ignore"):
        corr = cov / np.outer(d, d)
    values = {f: getattr(current, f) for f in fields}
    se = {f: float(se_z[i] * scale[f]) for i, f in enumerate(fields)}
    rel_se = {f: se[f] / max(abs(values[f]), typical[f]) for f in fields}
    pred = _prediction(sh, current, offsets)
    notes = []
    unexplained = []  # the same, short, for the refusals below
    for c, v in pred.rms.items():
        if c not in stages[-1]["channels"]:
            continue
        scale_c = 1.0 / w[c] if w[c] > 0 else math.inf
        if v > ADEQUACY_FACTOR * scale_c:
            unit = f"{v * 1e3:.3g} mm" if c == "x" else f"{v / 1e3:.3g} kPa"
            ref = f"{scale_c * 1e3:.3g} mm" if c == "x" else f"{scale_c / 1e3:.3g} kPa"
            unexplained.append(f"{c} errors of {unit} RMS, over {ADEQUACY_FACTOR:g}x {ref}")
            notes.append(
                f"the fitted model leaves {c} errors of {unit} RMS, more than "
                f"{ADEQUACY_FACTOR:g}x its residual scale ({ref}, 1/weight): it does not "
                "describe this log (e.g. a line with waves fitted with the lumped model), "
                "and the fitted fields may be biased"
            )
    if notes:
        warnings.warn("; ".join(notes), ModelInadequacyWarning, stacklevel=2)
    result = IdentificationResult(
        params=current,
        fields=fields,
        values=values,
        se=se,
        rel_se=rel_se,
        correlation=corr,
        initial={f: start[f] for f in fields},
        rms=pred.rms,
        residuals=r.fun,
        window=sh.W * sh.dt,
        plant=plant,
        stages=stages,
        prediction=pred,
        start_offsets=offsets.copy(),
        warnings=notes,
    )
    if check:
        for i, f in enumerate(fields):
            if r.active_mask[i] != 0:
                err = error(
                    f,
                    values[f],
                    "a field the log determines: the fit ran to its bound (a factor 10 "
                    "from the start, or 0), so the log or the other fields' values do "
                    "not explain it; fit the fields that set the same force or flow "
                    "together, or give a better start"
                    + (
                        f" (the {plant} model does not explain this log: it leaves "
                        f"{', '.join(unexplained)})"
                        if unexplained
                        else ""
                    ),
                )
                err.result = result
                raise err
        # Correlated pairs first (the later field of the pair is named), then the rest.
        for i, f in enumerate(fields):
            _check_corr(f, i, list(fields), cov, max_corr, values[f], result)
        for i, f in enumerate(fields):
            if not rel_se[f] <= max_rel_se:
                err = error(
                    f,
                    values[f],
                    "a field the log determines: its fitted relative standard error is "
                    f"{_pct(rel_se[f])} (limit {max_rel_se * 100:g} %): "
                    + _why(f, JtJ, i, list(fields), unexplained, plant),
                )
                err.result = result
                raise err
    return result


def _final_blocks(J, g: int, free_start: bool, sh: _Shooter, channels, nw: int) -> _Blocks:
    """The last stage's Jacobian (sparse in the offsets, as ``least_squares`` returns it
    with ``jac_sparsity``) in the blocks of :class:`_Blocks`, without densifying it."""
    if hasattr(J, "tocsc"):
        Jc = J.tocsc()
        Jg = Jc[:, :g].toarray()
        # one nonzero per row among the offsets: the row's own window's
        d = np.asarray(Jc[:, g:].sum(axis=1)).ravel() if free_start else None
    else:
        Jg = np.asarray(J)[:, :g]
        d = np.asarray(J)[:, g:].sum(axis=1) if free_start else None
    return _Blocks(Jg, d, sh.labels(channels), nw)


def _check_motion(fields, sh: _Shooter) -> None:
    v = sh.v0
    moving = np.abs(v) > MOTION_SPEED
    frac = float(np.mean(moving))
    for f in fields:
        if f not in _MOTION_FIELDS:
            continue
        if frac < 0.02:
            raise error(
                f,
                getattr(PlantParams(), f),
                "a field the log determines: friction needs motion, and the piston moves "
                f"faster than {MOTION_SPEED * 1e3:g} mm/s in {frac * 100:.2g} % of the "
                f"samples (max |v| {float(np.max(np.abs(v))) * 1e3:.3g} mm/s; at least 2 % "
                "is needed): log motion through the stroke (pneumri.excitation('ramps'))",
            )
        if f == "F_f" and (not np.any(v > MOTION_SPEED) or not np.any(v < -MOTION_SPEED)):
            raise error(
                f,
                getattr(PlantParams(), f),
                "a field the log determines: Coulomb friction needs motion in both "
                "directions, and the log moves one way only",
            )


def _check_gauge(data, params: PlantParams) -> None:
    """Refuses a closed-loop log whose pressures look gauge, not absolute: the piston
    moves inside the stroke (so the chamber holds the load, its mean pressure near the
    static force balance of ``params``), but the median ``p_v`` sits one atmosphere
    (``p_0``) below that balance rather than at or above it (the valve side of a moving
    piston's line sits above the balance, not half an atmosphere below it)."""
    x, p = data["x"], data["p_v"]
    half = params.L_c / 2
    inside = float(np.max(np.abs(x))) < 0.9 * half and float(np.ptp(x)) > 0.05 * half
    if not inside:
        return
    rest, atm, med = params.rest_pressure(), params.p_0, float(np.median(p))
    if med < rest - 0.5 * atm and abs(med + atm - rest) < 0.6 * atm:
        raise error(
            "log.p_v",
            f"median {med:.4g} Pa",
            f"absolute pressures near the force balance of the plant, {rest:.4g} Pa "
            f"(gauge pressures? add the atmospheric pressure, p_0 = {atm:g} Pa; or give "
            "the rig's p_b, d_f, areas with --params, or fit with --no-check)",
        )
