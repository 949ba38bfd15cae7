"""Results of runs, open-loop replays and frequency responses: the signals as numpy
arrays, with ``to_pandas()`` and ``plot()``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from . import _core

#: Units of the recorded signals (:data:`pneumri.SIGNALS`, and the line-preview law's
#: :data:`pneumri.LINE_PREVIEW_SIGNALS`), SI: ``A_u`` is the valve orifice area the command
#: ``u`` opens, ``b_hat``, ``F_f_hat``, ``d_f_hat`` the controller's estimates of the viscous
#: friction coefficient, the Coulomb friction and the offset force; ``p_a_hat``, ``p_l_hat``
#: the DSC observer's estimates, ``p_a_rec`` the line-preview law's reconstruction of the
#: chamber pressure ``est_delay`` ago; ``x_meas`` and ``p_v`` the sensor readings the
#: controller was given (position with any injected sensor fault, valve-side pressure;
#: with the high-fidelity plant's sensor noise).
SIGNAL_UNITS = {
    "t": "s",
    "x": "m",
    "v": "m/s",
    "x_d": "m",
    "p_a": "Pa",
    "p_l": "Pa",
    "p_a_hat": "Pa",
    "p_l_hat": "Pa",
    "p_a_rec": "Pa",
    "u": "V",
    "A_u": "m^2",
    "b_hat": "N s/m",
    "F_f_hat": "N",
    "d_f_hat": "N",
    "x_meas": "m",
    "p_v": "Pa",
}

#: Units of the :func:`simulate` metrics (``valve_saturation`` is a fraction of the steps).
METRIC_UNITS = {
    "max_abs_error": "m",
    "steady_error": "m",
    "rms_error": "m",
    "valve_saturation": "fraction",
    "observer_error": "Pa",
    "observer_error_p_l": "Pa",
    "reconstruction_error": "Pa",
    "steady_error_excl_edges": "m",
    "command_variation": "V/s",
    "steps": "count",
    "fault_steps": "count",
}


def _pandas(what: str):
    """pandas, imported when a result is first tabulated (it is not a dependency)."""
    try:
        import pandas as pd
    except ImportError as exc:
        raise ImportError(
            f"{what} needs pandas ({exc}); pip install pandas (or 'pneumri[sweep]')"
        ) from exc
    return pd


def _pyplot(what: str):
    """matplotlib's pyplot, imported when a result is first plotted."""
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise ImportError(f"{what} needs matplotlib ({exc}); pip install 'pneumri[plot]'") from exc
    return plt


def _frame(pd, index_name: str, index, columns: dict, units: dict, **attrs):
    """A DataFrame indexed by ``index`` (named ``index_name``), with ``units`` and the
    other ``attrs`` in ``df.attrs``."""
    df = pd.DataFrame(columns, index=pd.Index(np.asarray(index), name=index_name))
    df.attrs["units"] = dict(units)
    df.attrs.update(attrs)
    return df


@dataclass
class SimulationResult:
    """A closed-loop run: one sample per control step (SI units), and the metrics.

    ``trace`` is the ``(len(SIGNALS), steps)`` float64 array filled by the core; the named
    attributes (``t``, ``x``, ``x_d``, ``p_a``, ``u``, ...: ``signals``, which is
    :data:`SIGNALS` for the DSC and the comparison law and :data:`LINE_PREVIEW_SIGNALS`
    for line-preview; units in :data:`SIGNAL_UNITS`) are views of its rows (no copy), and
    ``dir(res)`` lists them (tab completion). The DSC records its observer's ``p_a_hat``,
    ``p_l_hat``; for the no-line-compensation controller they hold the measured ``p_a``
    its single-volume model uses; line-preview records ``p_a_rec``, its reconstruction of
    the chamber pressure ``est_delay`` ago (not an estimate of the present one).

    :meth:`to_pandas` tabulates the traces (a DataFrame indexed by ``t``), :meth:`plot`
    draws them (matplotlib), :meth:`to_dict` gives plain arrays."""

    metrics: dict[str, Any]
    trace: np.ndarray | None
    reference: str
    controller: str
    plant: str
    #: Counters of numerical trouble: ``substep_cap`` (plant periods whose substep count hit
    #: the integrator's cap ``n_max``: integrated with fewer substeps than its stability
    #: rule asked for), ``max_substeps`` and ``total_substeps`` (the plant's cost).
    warnings: dict[str, int] = field(default_factory=dict)
    signals: tuple[str, ...] = field(default=tuple(_core.SIGNALS), repr=False)

    def __getattr__(self, name: str) -> np.ndarray:
        signals = self.__dict__.get("signals", ())
        if name in signals:
            if self.trace is None:
                raise AttributeError(f"{name}: this run recorded no traces (record=False)")
            return self.trace[signals.index(name)]
        raise AttributeError(f"SimulationResult has no attribute {name!r}")

    def __dir__(self) -> list[str]:
        names = set(super().__dir__())
        if self.__dict__.get("trace") is not None:
            names.update(self.__dict__.get("signals", ()))
        return sorted(names)

    def to_dict(self) -> dict[str, np.ndarray]:
        """The traces as a dict of arrays (empty when not recorded)."""
        if self.trace is None:
            return {}
        return {name: self.trace[i] for i, name in enumerate(self.signals)}

    def _require_trace(self, what: str) -> None:
        if self.trace is None:
            raise ValueError(
                f"{what}: this run recorded no traces (record=False); run it with "
                "record=True to tabulate or plot it"
            )

    def to_pandas(self):
        """The traces as a pandas DataFrame indexed by the time ``t`` (s), one float64
        column per signal (``x``, ``v``, ``x_d``, ``p_a``, ..., SI units). ``df.attrs``
        holds ``units`` (signal -> unit, the index's included), ``reference``,
        ``controller``, ``plant``, ``metrics`` (SI; units in :data:`METRIC_UNITS`) and
        ``warnings``. The columns are copies: the DataFrame does not share the trace.

        Needs pandas (``pip install pandas``); raises ``ValueError`` for a run recorded
        with ``record=False``."""
        self._require_trace("to_pandas()")
        pd = _pandas("SimulationResult.to_pandas()")
        cols = {name: self.trace[i].copy() for i, name in enumerate(self.signals) if name != "t"}
        return _frame(
            pd,
            "t",
            self.trace[self.signals.index("t")].copy(),
            cols,
            {name: SIGNAL_UNITS.get(name, "") for name in self.signals},
            reference=self.reference,
            controller=self.controller,
            plant=self.plant,
            metrics=dict(self.metrics),
            warnings=dict(self.warnings),
        )

    def plot(self, *, figsize: tuple[float, float] = (9.0, 8.0)):
        """Plots the run (matplotlib): position and reference (mm), tracking error
        ``x - x_d`` (mm), chamber and line pressures, true and as the controller sees them
        (kPa: the DSC's observed ones; the measured ``p_a`` of the no-line-compensation
        controller, which has no observer; line-preview's reconstruction of ``p_a``, which
        runs ``est_delay`` late), and the valve command
        (V), against time. The title names the plant, the controller and the reference.
        Returns the ``matplotlib.figure.Figure``.

        Needs matplotlib (``pip install 'pneumri[plot]'``); raises ``ValueError`` for a
        run recorded with ``record=False``."""
        self._require_trace("plot()")
        plt = _pyplot("SimulationResult.plot()")
        t = self.t
        fig, axes = plt.subplots(4, 1, sharex=True, figsize=figsize, layout="constrained")
        ax = axes[0]
        ax.plot(t, self.x_d * 1e3, color="0.55", lw=1.2, label="reference $x_d$")
        ax.plot(t, self.x * 1e3, color="C0", lw=1.0, label="position $x$")
        ax.set_ylabel("position (mm)")
        ax.legend(loc="best", fontsize="small")
        ax = axes[1]
        ax.plot(t, (self.x - self.x_d) * 1e3, color="C3", lw=0.9)
        ax.axhline(0.0, color="0.7", lw=0.6)
        ax.set_ylabel("error $x - x_d$ (mm)")
        ax = axes[2]
        ax.plot(t, self.p_a / 1e3, color="C0", lw=1.0, label="$p_a$ true")
        ax.plot(t, self.p_l / 1e3, color="C2", lw=1.0, label="$p_l$ true")
        if "p_a_rec" in self.signals:
            ax.plot(
                t,
                self.p_a_rec / 1e3,
                "--",
                color="C1",
                lw=0.9,
                label="$p_a$ reconstructed, est_delay late (line-preview)",
            )
        else:
            estimated = "measured" if self.controller == "no-line-compensation" else "observed"
            ax.plot(t, self.p_a_hat / 1e3, "--", color="C1", lw=0.9, label=f"$p_a$ {estimated}")
            if self.controller != "no-line-compensation":
                ax.plot(t, self.p_l_hat / 1e3, "--", color="C4", lw=0.9, label=f"$p_l$ {estimated}")
        ax.set_ylabel("pressure (kPa)")
        ax.legend(loc="best", fontsize="small", ncols=2)
        ax = axes[3]
        ax.plot(t, self.u, color="C5", lw=0.8)
        ax.set_ylabel("valve command $u$ (V)")
        ax.set_xlabel("time $t$ (s)")
        ax.set_xlim(float(t[0]), float(t[-1]) if t.size > 1 else float(t[0]) + 1e-3)
        fig.suptitle(
            f"{self.plant} plant, {self.controller} controller, reference {self.reference}"
        )
        return fig


@dataclass
class OpenLoopResult:
    """An open-loop run: ``len(u) + 1`` samples (SI units: s, m, m/s, Pa) of the true
    ``t, x, v, p_a, p_l`` (``p_l`` the mean line pressure) and ``p_v`` (the valve port's),
    and of the sensor readings ``x_sensor, p_v_sensor`` (noisy and quantized on the
    high-fidelity plant, exact on the lumped one); ``u`` is the valve voltage log that
    drove it (V, ``len(u)`` samples, ``u[k]`` held over ``[t[k], t[k + 1])``) and ``plant``
    the plant's name.

    :meth:`to_pandas` tabulates it (a DataFrame indexed by ``t``), :meth:`plot` draws it."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    p_a: np.ndarray
    p_l: np.ndarray
    p_v: np.ndarray
    x_sensor: np.ndarray
    p_v_sensor: np.ndarray
    #: Counters of numerical trouble, as in :attr:`SimulationResult.warnings`.
    warnings: dict[str, int] = field(default_factory=dict)
    #: The valve voltages that drove the run, V (None if not given).
    u: np.ndarray | None = None
    #: ``"lumped"`` or ``"high-fidelity"``.
    plant: str = "lumped"

    #: Units of the columns of :meth:`to_pandas`.
    UNITS: ClassVar[dict[str, str]] = {
        "t": "s",
        "x": "m",
        "v": "m/s",
        "p_a": "Pa",
        "p_l": "Pa",
        "p_v": "Pa",
        "x_sensor": "m",
        "p_v_sensor": "Pa",
        "u": "V",
    }

    def to_pandas(self):
        """The run as a pandas DataFrame indexed by the time ``t`` (s): columns ``x, v,
        p_a, p_l, p_v, x_sensor, p_v_sensor`` and ``u`` (the voltage applied from that
        sample on; NaN at the last sample, after which none is applied), SI units.
        ``df.attrs`` holds ``units``, ``plant`` and ``warnings``. Needs pandas."""
        pd = _pandas("OpenLoopResult.to_pandas()")
        cols = {
            name: np.array(getattr(self, name), dtype=float)
            for name in ("x", "v", "p_a", "p_l", "p_v", "x_sensor", "p_v_sensor")
        }
        n = len(self.t)
        u = np.full(n, np.nan)
        if self.u is not None:
            k = min(len(self.u), n)
            u[:k] = np.asarray(self.u, dtype=float)[:k]
        cols["u"] = u
        return _frame(
            pd,
            "t",
            np.array(self.t, dtype=float),
            cols,
            self.UNITS,
            plant=self.plant,
            warnings=dict(self.warnings),
        )

    def plot(self, *, figsize: tuple[float, float] = (9.0, 7.0)):
        """Plots the run (matplotlib): position, true and as the sensor reads it (mm); the
        pressures ``p_a``, ``p_l``, ``p_v`` true and ``p_v`` as its sensor reads it (kPa);
        and the valve voltage (V), against time. The title names the plant. Returns the
        ``matplotlib.figure.Figure``. Needs matplotlib."""
        plt = _pyplot("OpenLoopResult.plot()")
        t = np.asarray(self.t)
        fig, axes = plt.subplots(3, 1, sharex=True, figsize=figsize, layout="constrained")
        ax = axes[0]
        ax.plot(t, np.asarray(self.x_sensor) * 1e3, color="0.6", lw=0.8, label="$x$ sensor")
        ax.plot(t, np.asarray(self.x) * 1e3, color="C0", lw=1.0, label="$x$ true")
        ax.set_ylabel("position (mm)")
        ax.legend(loc="best", fontsize="small")
        ax = axes[1]
        ax.plot(t, np.asarray(self.p_v_sensor) / 1e3, color="0.6", lw=0.8, label="$p_v$ sensor")
        ax.plot(t, np.asarray(self.p_v) / 1e3, color="C1", lw=1.0, label="$p_v$ true")
        ax.plot(t, np.asarray(self.p_l) / 1e3, color="C2", lw=1.0, label="$p_l$ true (mean)")
        ax.plot(t, np.asarray(self.p_a) / 1e3, color="C0", lw=1.0, label="$p_a$ true")
        ax.set_ylabel("pressure (kPa)")
        ax.legend(loc="best", fontsize="small", ncols=2)
        ax = axes[2]
        if self.u is not None and len(self.u):
            u = np.asarray(self.u, dtype=float)
            ax.step(t[: len(u)], u, where="post", color="C5", lw=0.8)
        ax.set_ylabel("valve command $u$ (V)")
        ax.set_xlabel("time $t$ (s)")
        fig.suptitle(f"open loop, {self.plant} plant")
        return fig


@dataclass
class FrequencyResponse:
    """The line's frequency response ``p_a/p_v`` (true pressures) at ``freqs`` (Hz):
    ``gain`` (dimensionless ``|p_a/p_v|``) and ``phase`` (rad, in (-pi, pi]; negative: the
    chamber lags the valve port). :meth:`to_pandas` tabulates it (indexed by frequency),
    :meth:`plot` draws the gain and the phase against frequency."""

    freqs: np.ndarray
    gain: np.ndarray
    phase: np.ndarray
    plant: str

    #: Units of :meth:`to_pandas` (index ``f`` and columns).
    UNITS: ClassVar[dict[str, str]] = {"f": "Hz", "gain": "1", "phase": "rad"}

    def to_pandas(self):
        """A pandas DataFrame indexed by the frequency ``f`` (Hz), columns ``gain``
        (``|p_a/p_v|``) and ``phase`` (rad); ``df.attrs`` holds ``units`` and ``plant``.
        Needs pandas."""
        pd = _pandas("FrequencyResponse.to_pandas()")
        return _frame(
            pd,
            "f",
            np.array(self.freqs, dtype=float),
            {
                "gain": np.array(self.gain, dtype=float),
                "phase": np.array(self.phase, dtype=float),
            },
            self.UNITS,
            plant=self.plant,
        )

    def plot(self, *, figsize: tuple[float, float] = (7.0, 6.0)):
        """A Bode plot (matplotlib): ``|p_a/p_v|`` (log scale) and its phase (degrees)
        against frequency (Hz, log scale). The title names the plant. Returns the
        ``matplotlib.figure.Figure``. Needs matplotlib."""
        plt = _pyplot("FrequencyResponse.plot()")
        f = np.asarray(self.freqs, dtype=float)
        fig, (ax_g, ax_p) = plt.subplots(2, 1, sharex=True, figsize=figsize, layout="constrained")
        from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

        gain = np.asarray(self.gain, dtype=float)
        ax_g.plot(f, gain, "o-", color="C0", ms=3, lw=1.0)
        positive = gain[np.isfinite(gain) & (gain > 0)]
        if positive.size and positive.max() > 10 * positive.min():
            ax_g.set_yscale("log")  # a gain over more than a decade
        ax_g.set_ylabel("gain $|p_a / p_v|$")
        ax_p.plot(f, np.degrees(np.asarray(self.phase)), "o-", color="C1", ms=3, lw=1.0)
        ax_p.set_ylabel("phase of $p_a / p_v$ (deg)")
        ax_p.set_xlabel("frequency $f$ (Hz)")
        ax_p.set_xscale("log")
        # Frequencies read as plain numbers at 1, 2 and 5 of each decade.
        ax_p.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax_p.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax_p.xaxis.set_minor_formatter(NullFormatter())
        for ax in (ax_g, ax_p):
            ax.grid(True, which="both", color="0.9", lw=0.6)
        fig.suptitle(f"line frequency response $p_a/p_v$, {self.plant} plant")
        return fig
