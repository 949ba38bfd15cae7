"""Every ```python block of README.md runs as written, each in a fresh interpreter.

A block runs in its own ``python -c`` in an empty temporary directory (so files it writes,
``log.csv``, ``runs/...``, land there), with the package on ``PYTHONPATH``. A block that
needs an optional extra is skipped only when that extra's module is missing from this
interpreter, and the skip names it; any other failure fails the test with the block's
stderr."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.DOTALL | re.MULTILINE)
MISSING = re.compile(r"No module named '([A-Za-z0-9_]+)")

# The import names of the optional extras of pyproject.toml (the only modules whose absence
# turns a failure into a skip).
OPTIONAL = {
    "matplotlib": "plot",
    "pandas": "sweep",
    "pyarrow": "sweep",
    "tqdm": "sweep",
    "scipy": "sweep / identify",
    "cma": "tune",
    "dask": "dask",
    "distributed": "dask",
    "ray": "ray",
    "gymnasium": "gym",
    "control": "control",
    "fmpy": "fmu",
}


def blocks() -> list[tuple[int, str]]:
    """``(line, code)`` of every ```python block of README.md, line 1-based."""
    text = README.read_text(encoding="utf-8")
    return [(text.count("\n", 0, m.start()) + 2, m.group(1)) for m in BLOCK.finditer(text)]


def test_the_readme_has_python_blocks():
    assert len(blocks()) >= 4


@pytest.mark.parametrize(("line", "code"), blocks(), ids=[f"line{n}" for n, _ in blocks()])
def test_readme_block_runs_as_written(line, code, tmp_path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT / "python"), *filter(None, [env.get("PYTHONPATH")])]
    )
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    if proc.returncode != 0:
        missing = MISSING.findall(proc.stderr)
        for name in missing:
            top = name.split(".")[0]
            if top in OPTIONAL and importlib.util.find_spec(top) is None:
                pytest.skip(
                    f"README block at line {line} needs pneumri[{OPTIONAL[top]}] "
                    f"({top} is not installed)"
                )
        pytest.fail(f"README block at line {line} failed:\n{proc.stderr[-3000:]}")
