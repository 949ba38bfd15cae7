"""Results that tabulate and plot: ``to_pandas()``, ``plot()`` and tab completion of
:class:`SimulationResult`, :class:`OpenLoopResult`, :class:`FrequencyResponse`, and the kept
traces of a sweep (:mod:`pneumri.sweep.traces`)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import pneumri
from pneumri import ParameterError, SimulationResult

pd = pytest.importorskip("pandas")
matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt

SIGNALS = tuple(pneumri.SIGNALS)


@pytest.fixture(scope="module")
def run():
    return pneumri.simulate("sine", duration=1.0)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# --------------------------------------------------------------------------- SimulationResult


def test_dir_lists_the_signals(run):
    names = dir(run)
    assert run.signals == tuple(pneumri.LINE_PREVIEW_SIGNALS)  # the default controller's
    for s in run.signals:
        assert s in names
    assert {"to_pandas", "plot", "to_dict", "metrics", "trace"} <= set(names)
    assert names == sorted(names)
    # A run without traces has no signal attributes, so completion does not offer them.
    bare = pneumri.simulate("sine", duration=0.1, record=False)
    assert "x" not in dir(bare) and "to_pandas" in dir(bare)


def test_to_pandas_is_indexed_by_time_with_units(run):
    df = run.to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert df.index.name == "t"
    assert np.array_equal(df.index.to_numpy(), run.t)
    assert list(df.columns) == [s for s in run.signals if s != "t"]
    for s in df.columns:
        assert df[s].dtype == np.float64
        assert np.array_equal(df[s].to_numpy(), getattr(run, s)), s
    units = df.attrs["units"]
    assert set(units) == set(run.signals)
    assert units["t"] == "s" and units["x"] == "m" and units["v"] == "m/s"
    assert units["p_a"] == units["p_a_rec"] == "Pa" and units["u"] == "V"
    dsc = pneumri.simulate("sine", controller="dsc", duration=0.2).to_pandas()
    assert list(dsc.columns) == [s for s in SIGNALS if s != "t"]
    assert dsc.attrs["units"]["p_a_hat"] == "Pa"
    assert all(units.values())
    assert df.attrs["reference"] == "sine"
    assert df.attrs["controller"] == "line-preview"
    assert df.attrs["plant"] == "lumped"
    assert df.attrs["metrics"] == run.metrics
    assert df.attrs["warnings"] == run.warnings
    # The table is a copy: editing it leaves the result alone.
    x0 = run.x[0]
    df.iloc[0, 0] = 123.0
    assert run.x[0] == x0


def test_to_pandas_without_traces_says_why():
    bare = pneumri.simulate("sine", duration=0.1, record=False)
    with pytest.raises(ValueError, match="record=False"):
        bare.to_pandas()
    with pytest.raises(ValueError, match="record=True"):
        bare.plot()


def test_to_pandas_needs_pandas_and_says_so(run, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # `import pandas` now fails
    with pytest.raises(ImportError, match="pip install pandas"):
        run.to_pandas()


def test_plot_needs_matplotlib_and_says_so(run, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r"pneumri\[plot\]"):
        run.plot()


def test_plot_shows_position_error_pressures_and_command(run):
    fig = run.plot()
    assert isinstance(fig, matplotlib.figure.Figure)
    axes = fig.axes
    assert len(axes) == 4
    title = fig._suptitle.get_text()
    assert "lumped" in title and "line-preview" in title and "sine" in title
    ylabels = [ax.get_ylabel() for ax in axes]
    assert "mm" in ylabels[0] and "mm" in ylabels[1]
    assert "kPa" in ylabels[2] and "V" in ylabels[3]
    # The error panel is x - x_d in mm; the position panel holds x and x_d.
    (err,) = axes[1].get_lines()[:1]
    np.testing.assert_allclose(err.get_ydata(), (run.x - run.x_d) * 1e3)
    labels = [line.get_label() for line in axes[0].get_lines()]
    assert any("reference" in s for s in labels) and any("position" in s for s in labels)
    pressure = [line.get_label() for line in axes[2].get_lines()]
    assert sum("true" in s for s in pressure) == 2
    # Line-preview has no observer: its reconstruction is labelled as one.
    assert sum("reconstructed" in s for s in pressure) == 1
    assert not any("observed" in s for s in pressure)
    dsc = pneumri.simulate("sine", controller="dsc", duration=0.3).plot()
    labels = [line.get_label() for line in dsc.axes[2].get_lines()]
    assert sum("observed" in s for s in labels) == 2
    np.testing.assert_allclose(axes[3].get_lines()[0].get_ydata(), run.u)


def test_plot_of_the_comparison_controller_and_the_hifi_plant():
    res = pneumri.simulate("sine", controller="no-line-compensation", duration=0.3)
    fig = res.plot()
    pressure = [line.get_label() for line in fig.axes[2].get_lines()]
    assert any("measured" in s for s in pressure)  # it has no observer
    assert not any("observed" in s for s in pressure)
    hifi = pneumri.simulate("sine", plant="high-fidelity", duration=0.2)
    assert "high-fidelity" in hifi.plot()._suptitle.get_text()
    assert hifi.to_pandas().attrs["plant"] == "high-fidelity"


# --------------------------------------------------------------------------- OpenLoopResult


def test_open_loop_to_pandas_and_plot():
    u = np.concatenate([np.full(50, 5.0), np.full(100, 6.0)])
    ol = pneumri.open_loop(u)
    assert ol.plant == "lumped"
    assert np.array_equal(ol.u, u)
    df = ol.to_pandas()
    assert df.index.name == "t" and np.array_equal(df.index.to_numpy(), ol.t)
    assert list(df.columns) == ["x", "v", "p_a", "p_l", "p_v", "x_sensor", "p_v_sensor", "u"]
    assert np.array_equal(df["x"].to_numpy(), ol.x)
    assert np.array_equal(df["p_v_sensor"].to_numpy(), ol.p_v_sensor)
    # u[k] is applied from sample k on; no voltage follows the last sample.
    assert np.array_equal(df["u"].to_numpy()[:-1], u) and np.isnan(df["u"].iloc[-1])
    assert df.attrs["units"]["u"] == "V" and df.attrs["units"]["p_v"] == "Pa"
    assert df.attrs["plant"] == "lumped"
    fig = ol.plot()
    assert len(fig.axes) == 3
    assert "open loop" in fig._suptitle.get_text() and "lumped" in fig._suptitle.get_text()
    hifi = pneumri.open_loop(u[:20], plant="high-fidelity", x0=-0.0625)
    assert hifi.to_pandas().attrs["plant"] == "high-fidelity"
    assert "high-fidelity" in hifi.plot()._suptitle.get_text()


def test_open_loop_result_built_by_hand_still_works():
    # u and plant are optional: a result built from arrays alone tabulates (u all NaN).
    t = np.arange(3) * 1e-3
    z = np.zeros(3)
    ol = pneumri.OpenLoopResult(t, z, z, z + 3e5, z + 3e5, z + 3e5, z, z + 3e5)
    df = ol.to_pandas()
    assert df["u"].isna().all() and df.attrs["plant"] == "lumped"


# --------------------------------------------------------------------------- FrequencyResponse


def test_frequency_response_to_pandas_and_plot():
    freqs = [0.5, 2.0, 8.0, 30.0]
    fr = pneumri.frequency_response(freqs, plant="lumped")
    df = fr.to_pandas()
    assert df.index.name == "f" and np.array_equal(df.index.to_numpy(), freqs)
    assert list(df.columns) == ["gain", "phase"]
    assert np.array_equal(df["gain"].to_numpy(), fr.gain)
    assert np.array_equal(df["phase"].to_numpy(), fr.phase)
    assert df.attrs["units"] == {"f": "Hz", "gain": "1", "phase": "rad"}
    assert df.attrs["plant"] == "lumped"
    fig = fr.plot()
    gain_ax, phase_ax = fig.axes
    assert "p_a / p_v" in gain_ax.get_ylabel()
    assert phase_ax.get_xscale() == "log"
    assert "Hz" in phase_ax.get_xlabel() and "deg" in phase_ax.get_ylabel()
    assert "lumped" in fig._suptitle.get_text()
    np.testing.assert_allclose(phase_ax.get_lines()[0].get_ydata(), np.degrees(fr.phase))
    # Frequencies read as plain numbers (1, 2, 5, 10, ...), not 2x10^0.
    fig.canvas.draw()
    ticks = [t.get_text() for t in phase_ax.get_xticklabels() if t.get_text()]
    assert ticks and not any("10^" in t or "times" in t for t in ticks), ticks
    assert "2" in ticks and "10" in ticks


# --------------------------------------------------------------------------- sweep traces


@pytest.fixture(scope="module")
def swept():
    return pneumri.sweep(
        {"L_l": [2.0, 6.0, 10.0]},
        reference="sine",
        duration=0.5,
        keep_traces=[0, 2],
        progress=False,
    )


def test_trace_frame_of_one_run(swept):
    frame = pneumri.sweep.trace_frame(swept, 2)
    direct = pneumri.simulate("sine", params={"L_l": 10.0}, duration=0.5).to_pandas()
    pd.testing.assert_frame_equal(frame, direct, check_flags=False)
    assert frame.attrs["units"] == direct.attrs["units"]
    assert frame.attrs["run_id"] == 2
    assert frame.attrs["swept"] == {"L_l": 10.0}
    assert frame.attrs["row"]["max_abs_error"] == swept.loc[2, "max_abs_error"]
    assert isinstance(pneumri.sweep.trace(swept, 2), SimulationResult)


def test_trace_frame_of_every_kept_run(swept):
    frame = pneumri.sweep.trace_frame(swept)
    assert frame.index.names == ["run_id", "t"]
    assert sorted(set(frame.index.get_level_values("run_id"))) == [0, 2]
    assert np.array_equal(frame.loc[0, "x"].to_numpy(), swept.attrs["traces"][0].x)
    assert set(frame.attrs["rows"]) == {0, 2}
    assert frame.attrs["units"]["x"] == "m"


def test_plot_trace_names_the_run(swept):
    fig = pneumri.sweep.plot_trace(swept, 0)
    title = fig._suptitle.get_text()
    assert "run 0" in title and "L_l = 2" in title and "sine" in title


def test_trace_frame_refuses_a_run_not_kept(swept):
    with pytest.raises(ParameterError, match=r"kept run ids are \[0, 2\]") as info:
        pneumri.sweep.trace_frame(swept, 1)
    assert info.value.field == "run_id"
    with pytest.raises(ParameterError):
        pneumri.sweep.trace_frame(swept, "0")
    bare = pneumri.sweep({"L_l": [2.0]}, reference="sine", duration=0.1, progress=False)
    with pytest.raises(ParameterError, match="keep_traces"):
        pneumri.sweep.trace_frame(bare)
    with pytest.raises(ParameterError, match="keep_traces"):
        pneumri.sweep.trace_frame(bare, 0)


def test_kept_traces_do_not_change_the_stored_chunks(tmp_path):
    # The helpers read df.attrs; the Parquet chunks hold the same columns with or without.
    a = pneumri.sweep({"L_l": [2.0, 6.0]}, reference="sine", duration=0.2, progress=False,
                      out=tmp_path / "a", keep_traces=True)  # fmt: skip
    b = pneumri.sweep({"L_l": [2.0, 6.0]}, reference="sine", duration=0.2, progress=False,
                      out=tmp_path / "b")  # fmt: skip
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "a"), pd.read_parquet(tmp_path / "b"))
    assert pneumri.sweep.trace_frame(a, 1).attrs["swept"] == {"L_l": 6.0}
    assert len(b.attrs["traces"]) == 0
