"""Planning a sweep: the fixed ``simulate()`` arguments, one run spec per run id, the
canonical form of a spec and its SHA-256 (``spec_hash``), and the runs whose traces are kept."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import _api, _core, validation
from .._api import Reference
from .._core import DscGains, LinePreviewGains, ParameterError, PlantParams
from ..scenarios import DT, OBSERVER_INIT
from ..validation import error
from .space import MODEL_PREFIX, _describe, _Plan, _reference_key

#: simulate() keywords a sweep fixes for every run.
FIXED_KEYS = tuple(k for k in _api.SIM_KEYS if k != "record")

_FORMAT = "pneumri-sweep/1"


def base_gains(gains: Any, controller: Any):
    """The base gains of a run of ``controller``: ``None`` (its law's defaults), a DSC
    preset name, a dict of the law's fields, or a gains object (refused if it is another
    law's)."""
    if not isinstance(controller, str):
        raise error("controller", controller, f"one of {', '.join(_core.CONTROLLER_NAMES)}")
    if isinstance(gains, str):
        if controller == "line-preview":
            raise error(
                "gains", gains, "a preset with controller dsc or no-line-compensation (the DSC's)"
            )
        return DscGains.preset(gains)
    return _core.gains_for(controller, gains)


def _base(kwargs: Mapping[str, Any], plan: _Plan) -> dict[str, Any]:
    """The fixed simulate() arguments, checked and resolved."""
    if "record" in kwargs:
        raise error("record", kwargs["record"], "not given (use keep_traces=)")
    unknown = sorted(set(kwargs) - set(FIXED_KEYS))
    if unknown:
        raise error(
            unknown[0],
            kwargs[unknown[0]],
            f"a keyword of sweep() or simulate(): {', '.join(FIXED_KEYS)}",
        )
    both = sorted(set(kwargs) & set(plan.columns))
    if both:
        raise error(both[0], kwargs[both[0]], "either swept or fixed, not both")
    base = dict(kwargs)
    if "reference" not in base and "reference" not in plan.columns:
        raise error("reference", None, "given (fixed, or swept in the space)")
    params = base.get("params")
    if params is None:
        params = PlantParams()
    elif isinstance(params, Mapping):
        params = PlantParams(**params)
    elif not isinstance(params, PlantParams):
        raise error("params", type(params).__name__, "a pneumri.PlantParams, a dict, or None")
    gains = base.get("gains")
    if isinstance(gains, Mapping):
        gains = dict(gains)
    elif not (gains is None or isinstance(gains, (str, DscGains, LinePreviewGains))):
        raise error(
            "gains",
            type(gains).__name__,
            "a pneumri.DscGains, a pneumri.LinePreviewGains, a dict, a preset name (the DSC's)",
        )
    # The gains are the controller's law's: resolved once per controller the sweep runs
    # (in `_runs`, so that a refusal names its run); a fixed controller's up front.
    base["params"], base["gains"] = params, gains
    base["_gains_by_controller"] = {}
    if "controller" not in plan.columns:
        controller = base.get("controller", _core.DEFAULT_CONTROLLER)
        base["_gains_by_controller"][controller] = base_gains(gains, controller)
    model = base.get("model")
    if model is not None and not isinstance(model, (Mapping, PlantParams)):
        raise error("model", type(model).__name__, "a pneumri.PlantParams, a dict, or None")
    if isinstance(model, Mapping):
        base["model"] = dict(model)
    return base


_HASHED = frozenset(
    ("reference", "controller", "plant", "params", "gains", "duration", "observer_init", "dt")
    + ("integrator", "record")
)


def _canonical(v: Any) -> Any:
    """JSON-able, exact (floats by repr) form of a simulate() argument value."""
    if isinstance(v, Mapping):
        return {str(k): _canonical(x) for k, x in sorted(v.items(), key=lambda kv: str(kv[0]))}
    if isinstance(v, (list, tuple)):
        return [_canonical(x) for x in v]
    if isinstance(v, np.ndarray):
        return {"ndarray": hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()}
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if v is None or isinstance(v, str):
        return v
    if hasattr(v, "to_dict"):
        return _canonical(v.to_dict())
    return repr(v)


def _model(model: Any) -> Any:
    """Canonical form of a ``simulate(model=...)`` value: ``None`` when the controller knows
    the true plant (``None`` or no overrides), else the full model or the overrides."""
    if model is None or (isinstance(model, Mapping) and not model):
        return None
    if isinstance(model, PlantParams):
        return {"params": _canonical(model)}
    return {"overrides": _canonical(model)}


def _others(run: Mapping[str, Any]) -> dict[str, Any]:
    """Canonical form of the run's simulate() arguments outside the fixed list of
    :func:`_spec_hash` (e.g. faults, hifi, model); a model equal to the truth is left out."""
    out = {k: _canonical(v) for k, v in run.items() if k not in _HASHED and k != "model"}
    model = _model(run.get("model"))
    if model is not None:
        out["model"] = model
    return out


def _spec_hash(run: Mapping[str, Any], cache: dict) -> str:
    """SHA-256 of everything that defines the run (the resolved simulate() arguments)."""

    def resolved(obj):
        key = id(obj)
        if key not in cache:
            cache[key] = (obj, obj.to_dict())
        return cache[key][1]

    ref = run["reference"]
    ref_obj = ref if isinstance(ref, Reference) else Reference(ref)
    duration = run.get("duration")
    if duration is None:
        duration = ref_obj.default_duration
    canon = [
        _FORMAT,
        _reference_key(ref_obj),
        run.get("controller", _core.DEFAULT_CONTROLLER),
        run.get("plant", "lumped"),
        resolved(run["params"]),
        resolved(run["gains"]),
        float(duration),
        float(run.get("observer_init", OBSERVER_INIT)),
        float(run.get("dt", DT)),
        # The plant's default integrator hashes as None however it is spelled.
        validation.integrator_key(run.get("integrator"), run.get("plant", "lumped")),
        # Any other simulate() argument (e.g. faults, model), in a canonical form.
        _others(run),
    ]
    return hashlib.sha256(json.dumps(canon, sort_keys=True).encode()).hexdigest()


def _runs(plan: _Plan, base: Mapping[str, Any]) -> tuple[list[dict], list[str]]:
    """One simulate_many() run dict per run id, and its spec hash; validated up front."""
    p_names = [k for k, kind in plan.kinds.items() if kind == "params"]
    m_names = [k for k, kind in plan.kinds.items() if kind == "model"]
    g_names = [k for k, kind in plan.kinds.items() if kind == "gains"]
    a_names = [k for k, kind in plan.kinds.items() if kind in ("label", "number")]
    fixed = {k: v for k, v in base.items() if k not in ("params", "gains", "_gains_by_controller")}
    by_controller = base["_gains_by_controller"]
    runs, hashes, cache, checked = [], [], {}, set()

    def resolved_params(p):
        key = id(p)
        if key not in cache:
            cache[key] = (p, p.to_dict())
        return cache[key][1].values()

    for i in range(plan.n):
        run = dict(fixed)
        for k in a_names:
            run[k] = plan.columns[k][i]
        try:
            p = base["params"]
            if p_names:
                p = p.replace(**{k: plan.columns[k][i] for k in p_names})
            controller = run.get("controller", _core.DEFAULT_CONTROLLER)
            if controller not in by_controller:
                by_controller[controller] = base_gains(base["gains"], controller)
            g = by_controller[controller]
            if g_names:
                g = g.replace(**{k: plan.columns[k][i] for k in g_names})
            run["params"], run["gains"] = p, g
            if m_names:
                over = {k[len(MODEL_PREFIX) :]: plan.columns[k][i] for k in m_names}
                m = base.get("model")
                run["model"] = (
                    m.replace(**over) if isinstance(m, PlantParams) else {**(m or {}), **over}
                )
            spec_hash = _spec_hash(run, cache)
            # The per-run spec checks (reference within the stroke, duration, dt, faults
            # against p_0, ...) depend on these only: every simulate() argument and every
            # plant parameter. Run them once per distinct combination.
            key = (
                _reference_key(run["reference"])
                if isinstance(run["reference"], Reference)
                else run["reference"],
                run.get("controller"),
                run.get("plant"),
                run.get("duration"),
                run.get("observer_init"),
                run.get("dt"),
                repr(run.get("integrator")),
                tuple(resolved_params(p)),
                json.dumps(_others(run)),
            )
            if key not in checked:
                kw = {k: v for k, v in run.items() if k != "reference"}
                _api.run_spec(run["reference"], record=False, **kw)
                checked.add(key)
        except ParameterError as exc:
            values = ", ".join(f"{k}={_describe(plan.columns[k][i])!r}" for k in plan.columns)
            exc.args = (f"run {i} ({values}): {exc.args[0] if exc.args else exc}",)
            raise
        runs.append(run)
        hashes.append(spec_hash)
    return runs, hashes


def _keep_mask(keep_traces, plan: _Plan) -> np.ndarray:
    mask = np.zeros(plan.n, dtype=bool)
    if keep_traces is None or keep_traces is False:
        return mask
    if keep_traces is True:
        mask[:] = True
    elif callable(keep_traces):
        for i in range(plan.n):
            row = {"run_id": i}
            if plan.sample is not None:
                row["sample"] = int(plan.sample[i])
            row.update({k: plan.columns[k][i] for k in plan.columns})
            mask[i] = bool(keep_traces(row))
    else:
        try:
            ids = [int(i) for i in keep_traces]
        except (TypeError, ValueError) as exc:
            raise error("keep_traces", keep_traces, "None, True, run ids, or a predicate") from exc
        bad = [i for i in ids if not 0 <= i < plan.n]
        if bad:
            raise error("keep_traces", bad[0], f"run ids in [0, {plan.n})")
        mask[ids] = True
    return mask
