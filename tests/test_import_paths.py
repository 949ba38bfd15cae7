"""Every import path and name the README shows resolves after a plain ``import pneumri``
(names only: nothing long-running is called)."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest

import pneumri

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def readme_names() -> list[str]:
    """The dotted ``pneumri.<name>...`` references of the README (public ones)."""
    names = set(re.findall(r"\bpneumri\.([A-Za-z][A-Za-z0-9_.]*[A-Za-z0-9_])", README))
    return sorted(names)


def test_the_readme_names_some_paths():
    names = readme_names()
    for expected in ("simulate", "sweep", "MonteCarlo", "tune.tune", "tune.robustness"):
        assert expected in names


def test_every_readme_name_resolves_after_a_plain_import():
    """In a fresh interpreter: only ``import pneumri``, then every dotted name of the README
    (``pneumri.tune.tune`` included) and the README's ``from ... import`` lines."""
    froms = sorted(set(re.findall(r"from (pneumri[\w.]*) import (\w+)", README)))
    assert ("pneumri.sweep", "RayExecutor") in froms
    script = textwrap.dedent(
        f"""
        import pneumri
        missing = []
        for dotted in {readme_names()!r}:
            obj = pneumri
            for part in dotted.split("."):
                if not hasattr(obj, part):
                    missing.append(dotted)
                    break
                obj = getattr(obj, part)
        print(missing)
        for module, name in {froms!r}:
            exec(f"from {{module}} import {{name}}")
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script], check=False, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    "name",
    ["simulate", "simulate_many", "open_loop", "tune.tune", "tune.robustness", "reproduce.run"],
)
def test_functions_are_callable(name):
    obj = pneumri
    for part in name.split("."):
        obj = getattr(obj, part)
    assert callable(obj)
    assert isinstance(obj, types.FunctionType)


@pytest.mark.parametrize(
    "name",
    ["Controller", "Plant", "PlantParams", "DscGains", "MonteCarlo", "Reference"],
)
def test_classes(name):
    assert inspect.isclass(getattr(pneumri, name))


def test_errors_are_exceptions():
    assert issubclass(pneumri.ParameterError, ValueError)
    for name in ("SimulationError", "MeasurementError"):
        assert issubclass(getattr(pneumri, name), Exception)


def test_readme_snippet_methods_exist():
    assert callable(pneumri.DscGains.preset)
    assert callable(pneumri.Controller.state_bytes)
    for name in ("step", "measure"):
        assert callable(getattr(pneumri.Plant, name))
    assert callable(pneumri.Controller.step)


def test_readme_field_lists_are_the_fields():
    """The symbols the README lists for ``PlantParams(**overrides)`` and ``DscGains``."""
    m = re.search(r"docs/model\.md\)\s+section 9 \(`([^`]+)`\s+and the true `([^`]+)`", README)
    assert m is not None
    for f in (m.group(1) + " " + m.group(2)).split():
        assert f in pneumri.PlantParams.fields, f
    m = re.search(r"`pneumri\.DscGains\(\*\*overrides\)` takes `([^`]+)`", README)
    assert m is not None
    for f in m.group(1).split():
        assert f in pneumri.DscGains.fields, f


def test_sweep_is_a_callable_package():
    """``pneumri.sweep(grid, ...)`` as the README calls it, and the package's names."""
    import pneumri.sweep as sweep_pkg
    from pneumri.sweep import RayExecutor, sweep

    assert pneumri.sweep is sweep_pkg
    assert isinstance(pneumri.sweep, types.ModuleType)
    assert callable(pneumri.sweep)
    assert isinstance(sweep, types.FunctionType)
    assert sweep is pneumri.sweep.sweep
    assert pneumri.sweep.RayExecutor is RayExecutor
    assert pneumri.sweep.MonteCarlo is pneumri.MonteCarlo
    assert pneumri.sweep.SweepInterrupted is pneumri.SweepInterrupted
    for name in ("load_config", "run_chunk", "build_id"):
        assert callable(getattr(pneumri.sweep, name))
    assert list(inspect.signature(pneumri.sweep).parameters)[:2] == ["space", "out"]
    # Calling the package calls the function (a bad name fails before any run).
    pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    with pytest.raises(pneumri.ParameterError, match="no_such_field"):
        pneumri.sweep({"no_such_field": [1.0]}, reference="sine", progress=False)


def test_reproduce_entry_points():
    from pneumri import reproduce

    for name in ("run", "execute", "main", "add_arguments"):
        assert callable(getattr(reproduce, name))
    out = subprocess.run(
        [sys.executable, "-m", "pneumri.reproduce", "--help"],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "--quick" in out.stdout


def test_console_script_resolves():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    module, _, attr = scripts["pneumri"].partition(":")
    mod = __import__(module, fromlist=[attr])
    assert callable(getattr(mod, attr))
