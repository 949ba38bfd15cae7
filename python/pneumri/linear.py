"""Linear models of the plants for python-control (``pip install 'pneumri[control]'``).

:func:`linearize` linearizes either plant's right-hand side about a rest point or any
point of a run, with the valve voltage held, and returns a ``control.StateSpace`` (or,
without python-control, a :class:`LinearModel` of plain arrays). The Jacobians come from
the Rust core (``pneu_core::linearize``): the lumped plant's are exact (analytic
derivatives of Eq. 6), the high-fidelity plant's are central differences of its
right-hand side (not of a simulation), with a relative step ``rel_step``
(docs/linearize.md gives the step study).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _core
from ._core import Plant, PlantParams
from .validation import error, hifi_options, plant_params_arg, real

__all__ = ["INPUTS", "OUTPUTS", "LinearModel", "linearize"]

#: The inputs a linear model can have: the valve voltage, V.
INPUTS = ("u",)
#: The outputs: position (m), velocity (m/s), chamber pressure, mean line pressure and
#: valve-port pressure (Pa). On the lumped plant ``p_v = p_l``.
OUTPUTS = ("x", "v", "p_a", "p_l", "p_v")

_STATE_KEYS = ("x", "v", "p_a", "p_l")


@dataclass(frozen=True)
class LinearModel:
    """``dz/dt = A dz + B du``, ``dy = C dz + D du`` about the operating point
    ``(z0, u0)`` (deviations from it), with the state, input and output names.
    ``f`` is the derivative at the point: zero at an equilibrium, otherwise the model is
    the first-order expansion of a moving point (``dz/dt = f + A dz + B du``)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    z0: np.ndarray
    u0: float
    f: np.ndarray
    plant: str
    method: str
    extra: dict[str, Any] = field(default_factory=dict)

    def to_statespace(self):
        """The ``control.StateSpace`` of this model (needs python-control)."""
        import control

        return control.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            states=list(self.states),
            inputs=list(self.inputs),
            outputs=list(self.outputs),
            name=f"pneumri-{self.plant}",
        )

    def frequency_response(self, freqs, output: str, input: str = "u") -> np.ndarray:
        """Complex response ``dy/du`` of ``output`` at the frequencies ``freqs`` (Hz),
        ``C (j w I - A)^-1 B + D`` by a dense solve per frequency."""
        i = self.outputs.index(output)
        j = self.inputs.index(input)
        n = self.A.shape[0]
        eye = np.eye(n)
        out = np.empty(len(freqs), dtype=complex)
        for k, f in enumerate(np.asarray(freqs, dtype=float)):
            x = np.linalg.solve(2j * np.pi * f * eye - self.A, self.B[:, j])
            out[k] = self.C[i] @ x + self.D[i, j]
        return out


def _operating_plant(
    plant: str, params: PlantParams, hifi, operating_point
) -> tuple[Plant, float | None]:
    """The step-API plant at the operating point, and the point's voltage if it gave one."""
    if isinstance(operating_point, Plant):
        if operating_point.plant != plant:
            raise error(
                "operating_point",
                f"a {operating_point.plant} Plant",
                f"a Plant of plant={plant!r} (the plant argument)",
            )
        return operating_point, None
    if operating_point is None:
        operating_point = {}
    if not isinstance(operating_point, Mapping):
        raise error(
            "operating_point",
            type(operating_point).__name__,
            "None (rest at mid-stroke), a dict of x, v, p_a, p_l, u, or a pneumri.Plant",
        )
    unknown = [k for k in operating_point if k not in (*_STATE_KEYS, "u")]
    if unknown:
        raise error(
            f"operating_point.{unknown[0]}",
            operating_point[unknown[0]],
            "a key of x, v, p_a, p_l (the state; missing ones at rest) or u (V)",
        )
    rest = params.rest_pressure()
    base = {"x": 0.0, "v": 0.0, "p_a": rest, "p_l": rest}
    state = tuple(
        real(f"operating_point.{k}", operating_point.get(k, base[k])) for k in _STATE_KEYS
    )
    u = operating_point.get("u")
    u = None if u is None else real("operating_point.u", u)
    return Plant(params, state, plant=plant, hifi=hifi), u


def _names(name: str, given, allowed: Sequence[str]) -> tuple[str, ...]:
    if isinstance(given, str) or not isinstance(given, Sequence) or not given:
        raise error(name, given, f"a non-empty list of names from {', '.join(allowed)}")
    for i, g in enumerate(given):
        if g not in allowed:
            raise error(f"{name}[{i}]", g, f"one of {', '.join(allowed)}")
    if len(set(given)) != len(given):
        raise error(name, given, "names without repeats")
    return tuple(given)


def linearize(
    plant: str = "lumped",
    params: PlantParams | Mapping[str, float] | None = None,
    operating_point: Mapping[str, float] | Plant | None = None,
    inputs: Sequence[str] = INPUTS,
    outputs: Sequence[str] = ("x", "p_v"),
    *,
    u: float | None = None,
    hifi: Mapping[str, float] | None = None,
    rel_step: float | None = None,
    form: str = "auto",
):
    """Linearizes a plant about an operating point with the valve voltage held.

    ``plant`` is ``"lumped"`` or ``"high-fidelity"`` (options ``hifi``), ``params`` its
    parameters. ``operating_point`` is ``None`` (at rest at mid-stroke: ``x = 0``, both
    pressures at the rest pressure, the valve closed at 5 V), a dict of the state ``x,
    v, p_a, p_l`` (missing ones at rest; on the high-fidelity plant a uniform line at
    ``p_l``) and the voltage ``u``, or a ``pneumri.Plant`` (its current state: any point
    of a run, e.g. after ``open_loop`` steps; its plant, parameters and options are used,
    ``params``/``hifi`` must then be None). ``u`` (V, in [0, 10]) is the held voltage
    (default: the operating point's ``u``, else 5 V). ``inputs`` is a list from
    :data:`INPUTS`, ``outputs`` from :data:`OUTPUTS`.

    The lumped plant's Jacobians are exact (analytic); ``rel_step`` must then be None.
    The high-fidelity plant's are central differences of its right-hand side with the
    relative step ``rel_step`` (default ``1e-6``). At a kink of the right-hand side (the
    closed valve at 5 V, whose charging and exhausting slopes differ; the chamber's
    ``alpha_in``/``alpha_out``) the model takes the mean of the two one-sided
    derivatives.

    ``form="auto"`` returns a ``control.StateSpace`` when python-control is installed,
    else a :class:`LinearModel`; ``"control"`` and ``"arrays"`` choose. The states are
    the plant's: ``x, v, p_a, p_l`` (lumped), ``x, v, p_a, p_1..p_N``, the line's modal
    states and the spool (high-fidelity)."""
    if not isinstance(plant, str) or plant not in _core.PLANT_NAMES:
        raise error("plant", plant, f"one of {', '.join(_core.PLANT_NAMES)}")
    if not isinstance(form, str) or form not in ("auto", "control", "arrays"):
        raise error("form", form, "'auto', 'control' or 'arrays'")
    inputs = _names("inputs", inputs, INPUTS)
    outputs = _names("outputs", outputs, OUTPUTS)
    if isinstance(operating_point, Plant):
        for name, value in (("params", params), ("hifi", hifi)):
            if value is not None:
                raise error(name, value, "None with a Plant as operating_point (its own)")
        params = PlantParams()  # not used: the Plant has its own
    else:
        params = plant_params_arg("params", params) or PlantParams()
        hifi = hifi_options(hifi)
    if plant == "lumped" and rel_step is not None:
        raise error("rel_step", rel_step, "None on the lumped plant (its Jacobians are exact)")
    step = _core.DEFAULT_REL_STEP if rel_step is None else real("rel_step", rel_step)
    op_plant, op_u = _operating_plant(plant, params, hifi, operating_point)
    if u is not None and op_u is not None:
        raise error("u", u, "None when operating_point gives u (one voltage)")
    u0 = 5.0 if u is None and op_u is None else real("u", u if u is not None else op_u)
    raw = _core.linearize(op_plant, u0, step)
    rows = [list(raw["outputs"]).index(o) for o in outputs]
    model = LinearModel(
        A=np.asarray(raw["a"]),
        B=np.asarray(raw["b"]).reshape(-1, 1)[:, [0 for _ in inputs]],
        C=np.asarray(raw["c"])[rows],
        D=np.zeros((len(outputs), len(inputs))),
        states=tuple(raw["states"]),
        inputs=inputs,
        outputs=outputs,
        z0=np.asarray(raw["z0"]),
        u0=u0,
        f=np.asarray(raw["f"]),
        plant=plant,
        method=raw["method"],
        extra={"rel_step": step if plant != "lumped" else None},
    )
    if form == "arrays":
        return model
    try:
        import control  # noqa: F401
    except ImportError:
        if form == "control":
            raise ModuleNotFoundError(
                "form='control' needs python-control: pip install 'pneumri[control]'",
                name="control",
            ) from None
        return model
    return model.to_statespace()
