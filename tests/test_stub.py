"""The type stub of the extension (``_core.pyi``) against the built module and the core:
``mypy.stubtest`` (run by scripts/test.sh) checks names and signatures; here every default
the stub states is the runtime's, and a default the core decides (``None`` in a signature)
is the same in Python, in the core and in the stub's documentation."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

import pneumri
from pneumri import _core

STUB = Path(_core.__file__).with_name("_core.pyi")


def _stub_defaults() -> dict[str, dict[str, object]]:
    """``qualified name -> {parameter: default}`` of every function and ``__new__`` in the
    stub (literal defaults only)."""
    tree = ast.parse(STUB.read_text(encoding="utf-8"))
    out: dict[str, dict[str, object]] = {}

    def defaults(fn: ast.FunctionDef) -> dict[str, object]:
        args = fn.args
        pos = args.posonlyargs + args.args
        pairs = list(zip(pos[len(pos) - len(args.defaults) :], args.defaults))
        pairs += [(a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults) if d is not None]
        return {a.arg: ast.literal_eval(d) for a, d in pairs}

    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            out[node.name] = defaults(node)
        elif isinstance(node, ast.ClassDef):
            for item in node.body:
                if isinstance(item, ast.FunctionDef) and item.name == "__new__":
                    out[node.name] = defaults(item)
    return out


STUB_DEFAULTS = _stub_defaults()


@pytest.mark.parametrize("name", sorted(STUB_DEFAULTS))
def test_every_stub_default_is_the_runtime_default(name):
    runtime = inspect.signature(getattr(_core, name))
    for param, default in STUB_DEFAULTS[name].items():
        assert param in runtime.parameters, f"{name}({param}): not a runtime parameter"
        assert runtime.parameters[param].default == default, f"{name}({param})"


def test_the_default_controller_is_one_everywhere():
    default = _core.DEFAULT_CONTROLLER
    assert default == "line-preview"
    # The core decides the run specification's and the step API's default ...
    assert STUB_DEFAULTS["RunSpec"]["controller"] is None
    assert _core.RunSpec("sine").controller == default
    assert _core.Controller().controller == default
    assert isinstance(_core.Controller().gains, pneumri.LinePreviewGains)
    # ... and the Python API takes it from there.
    assert inspect.signature(pneumri.simulate).parameters["controller"].default == default
    assert pneumri.simulate("sine", duration=0.1).controller == default
    assert isinstance(_core.gains_for(), pneumri.LinePreviewGains)
