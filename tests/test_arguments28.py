"""Boolean and numeric arguments and the CLI's file errors (issue 28): ``"no"`` is not a
bool, a NaN sample of an excitation is named, a NaN or negative ``--hifi-factor`` is
refused, and every file error through the CLI is one line with exit status 2."""

from __future__ import annotations

import os

import numpy as np
import pytest

import pneumri
from pneumri.cli import main
from pneumri.identification import Excitation


@pytest.fixture(scope="module")
def log():
    return pneumri.simulate_log(pneumri.excitation("closed-loop", duration=3, dither=0.1))


@pytest.mark.parametrize("name", ["staged", "check", "free_start", "check_units"])
@pytest.mark.parametrize("value", ["no", 0, None, "False"])
def test_identify_flags_must_be_bools(log, name, value):
    if name == "free_start" and value is None:
        pytest.skip("free_start=None is its documented default (by the window start)")
    with pytest.raises(pneumri.ParameterError, match=f"^{name} = .* True or False"):
        pneumri.identify(log, fields=["b"], **{name: value})


def test_simulate_log_flags_must_be_bools():
    ex = pneumri.excitation("steps", duration=1)
    for name in ("noise", "p_a"):
        with pytest.raises(pneumri.ParameterError, match=f"^{name} = 'no'"):
            pneumri.simulate_log(ex, **{name: "no"})


def test_a_nan_dither_sample_is_named():
    ex = pneumri.excitation("closed-loop", duration=2, dither=0.1)
    ex.dither[7] = np.nan  # changed in place after construction: caught before the run
    with pytest.raises(pneumri.ParameterError, match=r"excitation\.dither\[7\] = nan"):
        pneumri.simulate_log(ex)
    with pytest.raises(pneumri.ParameterError, match=r"excitation\.dither\[7\]"):
        Excitation("closed-loop", ex.t, ex.dt, x_d=ex.x_d, dx_d=ex.dx_d, ddx_d=ex.ddx_d,
                   dither=ex.dither)  # fmt: skip


def test_a_short_u_is_refused_not_an_index_error():
    ex = pneumri.excitation("steps", duration=1)
    with pytest.raises(pneumri.ParameterError, match=r"excitation\.u = 'length 995'"):
        Excitation("steps", ex.t, ex.dt, u=ex.u[:-5])
    ex.u = ex.u[:-5]
    with pytest.raises(pneumri.ParameterError, match=r"excitation\.u"):
        pneumri.simulate_log(ex)


@pytest.mark.parametrize("hifi", ["abc", 3, ["n_segments"]])
def test_hifi_must_be_a_mapping(log, hifi):
    with pytest.raises(pneumri.ParameterError, match="^hifi = "):
        pneumri.identify(log, fields=["b"], plant="high-fidelity", hifi=hifi)


@pytest.mark.parametrize("params", ["abc", {1: 2}, {"m": "x"}, {"zz": 1}])
def test_params_of_the_wrong_kind_are_refused(log, params):
    with pytest.raises(pneumri.ParameterError):
        pneumri.identify(log, fields=["b"], params=params)


def _cli(capsys, *argv):
    rc = main(list(argv))
    err = capsys.readouterr().err.strip()
    return rc, err


@pytest.mark.parametrize("value", ["nan", "-1", "0", "inf"])
def test_tune_hifi_factor_refused(capsys, value):
    rc, err = _cli(capsys, "tune", "--budget", "1", "--hifi-factor", value)
    assert rc == 2
    assert err.count("\n") == 0 and "--hifi-factor" in err and "> 0" in err, err


@pytest.fixture(scope="module")
def files(tmp_path_factory, log):
    d = tmp_path_factory.mktemp("files")
    good = d / "good.csv"
    header = ",".join(log)
    rows = "\n".join(",".join(repr(float(log[c][k])) for c in log) for k in range(log["t"].size))
    good.write_text(header + "\n" + rows + "\n")
    (d / "latin1.csv").write_bytes(b"t,u,x,p_v\n# caf\xe9\n")
    (d / "empty.csv").write_bytes(b"")
    (d / "bad.parquet").write_bytes(b"garbage")
    (d / "deep.json").write_bytes(b"[" * 100_000 + b"]" * 100_000)
    (d / "big.json").write_bytes(b'{"m": ' + b"9" * 400 + b"}")
    os.symlink("/dev/zero", d / "zero.json")
    return d


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["identify", "{d}/latin1.csv"], "byte 15"),
        (["identify", "{d}/empty.csv"], "empty.csv"),
        (["identify", "{d}/missing.csv"], "missing.csv"),
        (["identify", "{d}/bad.parquet"], "bad.parquet"),
        (["identify", "{d}"], "a file name ending in .csv or .parquet"),
        (["identify", "{d}/good.csv", "--params", "{d}/zero.json"], "special file"),
        (["identify", "{d}/good.csv", "--params", "{d}/deep.json"], "nested"),
        (["identify", "{d}/good.csv", "--params", "{d}/big.json"], "400 digits"),
        (["identify", "{d}/good.csv", "--params", "{d}"], "a directory"),
        (["identify", "{d}/good.csv", "--plot", "{d}/x.xyz"], "--plot"),
        (["identify", "{d}/good.csv", "--plot", "/nonexistent/x.png"], "--plot"),
        (["identify", "{d}/good.csv", "--out", "/nonexistent/x.json"], "--out"),
        (["simulate", "sine", "--params", "{d}/zero.json"], "special file"),
        (["simulate", "sine", "--params", "{d}/latin1.csv"], "UTF-8"),
    ],
)
def test_cli_file_errors_are_one_line_exit_2(capsys, files, argv, needle):
    rc, err = _cli(capsys, *(a.format(d=files) for a in argv))
    assert rc == 2, err
    lines = err.splitlines()
    assert len(lines) == 1 and "error: " in lines[0] and needle in lines[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize("controller", ["dsc", "line-preview"])
def test_every_bit_flip_of_a_controller_checkpoint_is_refused(controller):
    ctl = pneumri.Controller(controller=controller, dt=1e-3)
    for k in range(30):
        ctl.step(1e-4 * k, 2e5 + 50 * k, 0.01, 0.0, 0.0)
    good = ctl.state_bytes()
    assert good[-4:] == _crc32c(good[:-4]).to_bytes(4, "little")  # an independent CRC
    accepted = 0
    for bit in range(len(good) * 8):
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        try:
            ctl.restore(bytes(bad))
        except pneumri.ParameterError:
            continue
        accepted += 1
    assert accepted == 0
    bad = bytearray(good)
    bad[100] ^= 8
    with pytest.raises(pneumri.ParameterError, match="checksum mismatch: the bytes are corrupted"):
        ctl.restore(bytes(bad))
    assert ctl.state_bytes() == good  # the state kept


def test_every_bit_flip_of_a_plant_checkpoint_is_refused():
    plant = pneumri.Plant()
    for _ in range(20):
        plant.step(6.0)
    good = plant.state_bytes()
    assert good[:8] == b"PNEUPS02" and len(good) == 52
    for bit in range(len(good) * 8):
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(pneumri.ParameterError):
            plant.restore(bytes(bad))


def _crc32c(data: bytes) -> int:
    """CRC-32C written from its definition (RFC 3720): reflected 0x82F63B78."""
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


@pytest.mark.parametrize(
    ("field", "params", "hifi"),
    [
        ("n_segments", {}, {"n_segments": 1000}),
        ("n_segments", {}, {"n_segments": 10000}),
        ("n_segments", {"L_l": 0.01, "V_l": 0.01 * pneumri.PlantParams().A_l}, {}),
        ("leakage_area", {}, {"leakage_area": 1.0}),
        ("needle_k", {}, {"needle_k": 1e15}),
        ("needle_c", {}, {"needle_c": 1e15}),
    ],
)
def test_costly_high_fidelity_options_are_refused_before_running(field, params, hifi):
    with pytest.raises(pneumri.ParameterError, match=f"^{field} = .*estimated") as info:
        pneumri.simulate("sine", duration=1.0, params=params, plant="high-fidelity", hifi=hifi)
    assert info.value.field == field
