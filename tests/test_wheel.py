"""The built abi3 wheel installs and runs in a fresh virtual environment without a Rust
toolchain: ``maturin build --release`` (reusing ``target/``, so it takes seconds once the
crates are built), a new venv, ``pip install --no-deps`` of the wheel plus numpy, then a
short simulation with every directory holding ``cargo``, ``rustc`` or ``rustup`` removed
from ``PATH``. Runs in CI (``scripts/test.sh`` installs maturin); deselect locally with
``-m "not wheel"``."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RUST_TOOLS = ("cargo", "rustc", "rustup")


def maturin_command() -> list[str] | None:
    """How to call maturin here: its executable, or the module of the maturin package."""
    exe = shutil.which("maturin")
    if exe is not None:
        return [exe]
    probe = subprocess.run(
        [sys.executable, "-m", "maturin", "--version"], capture_output=True, check=False
    )
    return [sys.executable, "-m", "maturin"] if probe.returncode == 0 else None


MATURIN = maturin_command()

pytestmark = [
    pytest.mark.wheel,
    pytest.mark.skipif(
        MATURIN is None,
        reason="maturin is not installed (pip install maturin, or the test extra)",
    ),
]


def without_rust(path: str) -> str:
    """``path`` without the directories that hold a Rust tool."""
    keep = [
        d
        for d in path.split(os.pathsep)
        if d and not any((Path(d) / tool).exists() for tool in RUST_TOOLS)
    ]
    return os.pathsep.join(keep)


def run(cmd: list[str], **kwargs) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, **kwargs)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc


def test_the_abi3_wheel_installs_and_runs_without_a_rust_toolchain(tmp_path):
    assert MATURIN is not None
    wheels = tmp_path / "wheels"
    run([*MATURIN, "build", "--release", "-o", str(wheels)], cwd=ROOT, timeout=900)
    built = sorted(wheels.glob("pneumri-*.whl"))
    assert len(built) == 1, built
    wheel = built[0]
    assert "-abi3-" in wheel.name, f"not an abi3 wheel: {wheel.name}"

    venv = tmp_path / "venv"
    run([sys.executable, "-m", "venv", str(venv)], timeout=300)
    python = venv / ("Scripts" if os.name == "nt" else "bin") / "python"
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("CARGO", "CARGO_HOME", "RUSTC", "RUSTUP_HOME", "RUSTUP_TOOLCHAIN")
        and not k.startswith(("PYTHON", "VIRTUAL_ENV", "CONDA"))
    }
    env["PATH"] = os.pathsep.join([str(python.parent), without_rust(os.environ.get("PATH", ""))])
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    pip = [str(python), "-m", "pip", "install", "--quiet"]
    run([*pip, "--no-deps", str(wheel)], env=env, cwd=tmp_path, timeout=300)
    # The numpy this environment runs (pip's cache usually has it).
    run([*pip, f"numpy=={np.__version__}"], env=env, cwd=tmp_path, timeout=600)

    check = textwrap.dedent(
        f"""
        import shutil, sys
        missing = [t for t in {RUST_TOOLS!r} if shutil.which(t) is not None]
        assert not missing, f"Rust tools still on PATH: {{missing}}"
        import pneumri
        assert pneumri.__file__.startswith({str(venv)!r}), pneumri.__file__
        res = pneumri.simulate("sine", duration=0.1)
        assert res.x.shape == (100,), res.x.shape
        print(pneumri.__file__, res.metrics["max_abs_error"])
        """
    )
    out = run([str(python), "-c", check], env=env, cwd=tmp_path, timeout=120)
    assert "site-packages" in out.stdout
