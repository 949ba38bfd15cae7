"""The result of :func:`pneumri.identification.identify`: :class:`IdentificationResult`
(summary, JSON, prediction of another log, plot) and :class:`ModelInadequacyWarning`."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._core import PlantParams
from ..validation import (
    error,
)
from .shooting import Prediction, predict


class ModelInadequacyWarning(UserWarning):
    """The fitted model leaves prediction errors far above the sensor noise: it does not
    describe the log, and its fitted fields may be biased."""


@dataclass
class IdentificationResult:
    """The result of :func:`identify`.

    ``params`` is the fitted ``PlantParams`` (the fields not fitted as given);
    ``values``, ``se`` (standard errors from the least-squares Jacobian ``J`` at the
    solution: the window-clustered sandwich ``B M B``, ``B = (J^T J)^-1``, ``M`` the sum
    over windows of ``g g^T``, ``g = J_w^T r_w``, so residuals correlated within a window
    count once per window; never below the white-residual ``s^2 (J^T J)^-1``) and
    ``rel_se`` (the
    standard error over ``max(|value|, the field's default)``) per fitted field;
    ``correlation`` the correlation matrix of the estimates (in ``fields`` order);
    ``initial`` the starting values; ``rms`` the fit's RMS prediction error per channel
    (m, Pa); ``residuals`` the weighted residual vector; ``stages`` a record of each
    least-squares stage; ``prediction`` the fit's multiple-shooting prediction of the log
    (:class:`Prediction`, for :meth:`plot`)."""

    params: PlantParams
    fields: tuple[str, ...]
    values: dict[str, float]
    se: dict[str, float]
    rel_se: dict[str, float]
    correlation: np.ndarray
    initial: dict[str, float]
    rms: dict[str, float]
    residuals: np.ndarray
    window: float
    plant: str
    stages: list[dict[str, Any]] = field(default_factory=list)
    prediction: Prediction | None = None
    method: str = "multiple shooting"
    #: The fitted start-pressure corrections of the windows, Pa (``free_start=True``).
    start_offsets: np.ndarray | None = None
    #: Why the fitted model may not describe the log (also issued as
    #: :class:`ModelInadequacyWarning`): a channel's RMS error above
    #: :data:`ADEQUACY_FACTOR` times its residual scale.
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> str:
        """A table of the fitted fields: value, standard error, start value."""
        lines = [f"{'field':8} {'value':>12} {'std err':>11} {'rel':>7} {'start':>12}"]
        for f in self.fields:
            lines.append(
                f"{f:8} {self.values[f]:12.5g} {self.se[f]:11.3g} "
                f"{self.rel_se[f] * 100:6.2f}% {self.initial[f]:12.5g}"
            )
        lines.append(
            f"rms prediction error ({self.method}, {self.window:g} s windows): "
            + ", ".join(
                f"{k} {v * 1e3:.3f} mm" if k == "x" else f"{k} {v / 1e3:.3f} kPa"
                for k, v in self.rms.items()
            )
        )
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``params`` (every PlantParams field), ``identified`` (value,
        standard error per fitted field), ``rms``, ``window``, ``plant``, ``method``."""
        return {
            "params": self.params.to_dict(),
            "identified": {
                f: {"value": self.values[f], "se": self.se[f], "start": self.initial[f]}
                for f in self.fields
            },
            "rms": self.rms,
            "window": self.window,
            "plant": self.plant,
            "method": self.method,
        }

    def save(self, path: str | os.PathLike) -> None:
        """Writes :meth:`to_dict` as JSON (read back with :func:`load_params`)."""
        with open(path, "w", encoding="utf-8") as f:
            json.dump(self.to_dict(), f, indent=2)

    def predict(self, log: Any, *, window: float = 1.0, workers: int | None = None) -> Prediction:
        """The fitted model's multiple-shooting prediction of another ``log`` (windows of
        ``window`` s from the measured state, as in the fit): use a held-out log."""
        return predict(log, params=self.params, window=window, plant=self.plant, workers=workers)

    def plot(self, ax=None):
        """Plots the log against the fit's window predictions (position, valve pressure)
        and their errors, one unit per axis (``ax``: four axes, or three with the pressure
        error on a second y axis of the third); needs matplotlib. Returns the figure."""
        import matplotlib.pyplot as plt

        pr = self.prediction
        if pr is None:
            raise error("prediction", None, "a result with its prediction")
        if ax is None:
            fig, ax = plt.subplots(4, 1, sharex=True, figsize=(9, 8.5), layout="constrained")
        else:
            fig = ax[0].figure
        ax[0].plot(pr.t, pr.measured["x"] * 1e3, lw=0.8, label="log")
        ax[0].plot(pr.t, pr.x * 1e3, lw=0.8, label="model (windows)")
        ax[0].set_ylabel("x [mm]")
        ax[0].legend(loc="upper right")
        ax[1].plot(pr.t, pr.measured["p_v"] / 1e5, lw=0.8, label="log")
        ax[1].plot(pr.t, pr.p_v / 1e5, lw=0.8, label="model (windows)")
        ax[1].set_ylabel("p_v [bar]")
        ax[1].legend(loc="upper right")
        ax[2].plot(pr.t, (pr.x - pr.measured["x"]) * 1e3, lw=0.6, color="C0")
        ax[2].set_ylabel("x error [mm]")
        ap = ax[3] if len(ax) > 3 else ax[2].twinx()
        ap.plot(pr.t, (pr.p_v - pr.measured["p_v"]) / 1e3, lw=0.6, color="C3")
        if len(ax) > 3:
            ap.set_ylabel("p_v error [kPa]")
        else:
            ap.set_ylabel("p_v error [kPa]", color="C3")
        ax[-1].set_xlabel("t [s]")
        fig.suptitle(
            f"identify ({self.method}, {self.window:g} s windows): "
            + ", ".join(f"{f}={self.values[f]:.4g}" for f in self.fields)
        )
        return fig
