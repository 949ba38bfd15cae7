"""The C API (``crates/pneu_ffi``) against the Python step API, bit for bit.

``examples/c/closed_loop.c`` is compiled with the system ``cc`` against the static library
``libpneu_ffi.a`` and the committed header, runs the paper's 10 s ``sine`` closed loop and
writes its trace; the same loop through ``pneumri.Controller`` and ``pneumri.Plant`` must
give the same doubles, for every controller kind and with a checkpoint halfway. Skipped
when the static library has not been built (``cargo build --release -p pneu_ffi`` or
``cargo test --release -p pneu_ffi``) or no C compiler is found.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
from pathlib import Path

import pytest

import pneumri

ROOT = Path(__file__).resolve().parent.parent
DT = 1e-3
STEPS = 10_000


def _static_lib() -> Path | None:
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    found = [
        p
        for p in (
            target / "release" / "libpneu_ffi.a",
            target / "release" / "deps" / "libpneu_ffi.a",
        )
        if p.exists()
    ]
    # `cargo build` copies the library up to release/, `cargo test` leaves it in deps/.
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


LIB = _static_lib()
CC = shutil.which("cc")
pytestmark = pytest.mark.skipif(
    LIB is None or CC is None,
    reason="needs target/release/libpneu_ffi.a (cargo build --release -p pneu_ffi) and cc",
)


@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory: pytest.TempPathFactory) -> Path:
    exe = tmp_path_factory.mktemp("ffi") / "closed_loop"
    subprocess.run(
        [
            str(CC),
            "-std=c11",
            "-O2",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-I",
            str(ROOT / "crates" / "pneu_ffi" / "include"),
            str(ROOT / "examples" / "c" / "closed_loop.c"),
            str(LIB),
            "-lpthread",
            "-ldl",
            "-lm",
            "-o",
            str(exe),
        ],
        check=True,
    )
    return exe


def _c_trace(exe: Path, tmp_path: Path, *args: str) -> list[tuple[int, float, float, float]]:
    trace = tmp_path / "trace.txt"
    subprocess.run([str(exe), *args, "--trace", str(trace)], check=True, capture_output=True)
    rows = []
    for line in trace.read_text().splitlines():
        k, u, x, p_v = line.split()
        rows.append((int(k), float(u), float(x), float(p_v)))
    return rows


def _python_trace(controller: str) -> list[tuple[int, float, float, float]]:
    """The README's hardware-in-the-loop loop: defaults, the plant at x = -0.0625."""
    ctrl = pneumri.Controller(controller=controller)
    plant = pneumri.Plant(state0=(-0.0625, 0.0, 2.807e5, 2.807e5))
    x, p_v = plant.measure()
    rows = []
    for k in range(STEPS):
        t = k * DT
        s, c = math.sin(math.pi * t), math.cos(math.pi * t)
        # The comparison controller measures the chamber pressure p_a.
        p = plant.state[2] if ctrl.measures == "p_a" else p_v
        u = ctrl.step(x, p, -0.0625 * c, 0.0625 * math.pi * s, 0.0625 * math.pi * math.pi * c)
        x, p_v = plant.step(u)
        rows.append((k, u, x, p_v))
    return rows


def _assert_same(c_rows: list, py_rows: list) -> None:
    assert len(c_rows) == STEPS
    for c_row, py_row in zip(c_rows, py_rows):
        # Exact: %.17g round-trips doubles, and == on floats compares the values bit for bit
        # (no NaNs occur).
        assert c_row == py_row, f"first difference at step {c_row[0]}: C {c_row} vs {py_row}"


@pytest.mark.parametrize("controller", ["line-preview", "dsc", "no-line-compensation"])
def test_c_loop_equals_the_python_step_api(
    closed_loop: Path, tmp_path: Path, controller: str
) -> None:
    py_rows = _python_trace(controller)
    _assert_same(_c_trace(closed_loop, tmp_path, "--controller", controller), py_rows)
    # Save, free, new, restore at 5 s: the resumed run is the same run.
    resumed = _c_trace(closed_loop, tmp_path, "--controller", controller, "--checkpoint", "5000")
    _assert_same(resumed, py_rows)


def test_c_and_python_run_the_same_loop_from_the_same_files(
    closed_loop: Path, tmp_path: Path
) -> None:
    """A rig's parameter file (with A_l, V_l consistent with D_l, L_l, in file order) and
    a gains file of pneumri tune: the C host (pneu_config_load_params / _load_gains) and
    Python (pneumri.load_params / load_gains) run the same loop, bit for bit."""
    import json

    rig = {"L_l": 5.0, "D_l": 0.004, "A_l": 1.2566370614359172e-05,
           "V_l": 6.283185307179586e-05, "b": 7.5, "F_f": 1.6, "A_max": 2.2e-6}  # fmt: skip
    params_file = tmp_path / "rig.json"
    params_file.write_text(json.dumps({"params": rig, "identified": {"b": {"se": 0.1}}}))
    gains = pneumri.LinePreviewGains(kp=180.0, ki=40.5, preview=0.031)
    gains_file = tmp_path / "gains.json"
    pneumri.save_gains(gains_file, "line-preview", gains, score=1.0, set_by="nominal sine")
    args = ("--params", str(params_file), "--gains", str(gains_file), "--steps", str(STEPS))
    c_rows = _c_trace(closed_loop, tmp_path, *args)
    params = pneumri.load_params(params_file)
    lf = pneumri.load_gains(gains_file)
    assert params.L_l == 5.0 and lf.gains == gains
    _assert_same(c_rows, _python_rig_loop(params, lf.gains, lf.controller))
    # The same files without the rig: another loop (the files took effect).
    assert c_rows != _python_trace("line-preview")


def _python_rig_loop(params, gains, controller) -> list:
    """The C host's loop (``closed_loop --params --gains``) through the Python step API."""
    ctrl = pneumri.Controller(model=params, gains=gains, controller=controller)
    plant = pneumri.Plant(params, state0=(-0.0625, 0.0, 2.807e5, 2.807e5))
    x, p_v = plant.measure()
    py_rows = []
    for k in range(STEPS):
        t = k * DT
        s, c = math.sin(math.pi * t), math.cos(math.pi * t)
        u = ctrl.step(x, p_v, -0.0625 * c, 0.0625 * math.pi * s, 0.0625 * math.pi * math.pi * c)
        x, p_v = plant.step(u)
        py_rows.append((k, u, x, p_v))
    return py_rows


def test_a_rig_commissioned_from_python_runs_from_c(closed_loop: Path, tmp_path: Path) -> None:
    """``pneumri.commission(...).save(path)`` writes what the C host loads: the commissioned
    model in C and in Python run the same loop, bit for bit."""
    truth = pneumri.PlantParams(b=4.0, F_f=1.5, d_f=-1.0)
    res = pneumri.commission(pneumri.Plant(truth), plant="lumped", duration=8.0)
    params_file = tmp_path / "rig.json"
    res.save(params_file)
    # The one file is both the parameter file and the gains file.
    args = ("--params", str(params_file), "--gains", str(params_file), "--steps", str(STEPS))
    c_rows = _c_trace(closed_loop, tmp_path, *args)
    assert pneumri.load_params(params_file) == res.params
    _assert_same(c_rows, _python_rig_loop(res.params, res.gains, "line-preview"))


def test_c_refuses_an_inconsistent_line_and_a_foreign_gain(closed_loop: Path, tmp_path: Path):
    """An explicit V_l that is not A_l L_l is refused by the C loader as by Python, naming
    V_l; a DSC gain in a line-preview gains file is refused naming it."""
    import json

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"L_l": 5.0, "V_l": 1.257e-4}))
    r = subprocess.run([str(closed_loop), "--params", str(bad), "--steps", "1"],
                       capture_output=True, text=True, check=False)  # fmt: skip
    assert r.returncode != 0 and "V_l" in r.stderr
    with pytest.raises(pneumri.ParameterError, match="V_l"):
        pneumri.load_params(bad)
    foreign = tmp_path / "g.json"
    foreign.write_text(json.dumps({"controller": "line-preview", "gains": {"k1": 20.0}}))
    r = subprocess.run([str(closed_loop), "--gains", str(foreign), "--steps", "1"],
                       capture_output=True, text=True, check=False)  # fmt: skip
    assert r.returncode != 0 and "k1" in r.stderr
    with pytest.raises(pneumri.ParameterError, match="k1"):
        pneumri.load_gains(foreign)
