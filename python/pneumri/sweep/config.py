"""Sweep configs: ``pneumri sweep CONFIG.toml`` reads its TOML file with :func:`load_config`."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..validation import error

_CONFIG_TABLES = ("simulate", "grid", "monte_carlo", "sweep")
_SWEEP_OPTIONS = ("out", "csv", "workers", "chunk_size", "progress")


def load_config(path: str | os.PathLike) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """Reads a sweep config (TOML, format in the module documentation).

    Returns ``(space, simulate_kwargs, options)``: ``sweep(space, **options_for_sweep,
    **simulate_kwargs)`` runs it; ``options`` holds the ``[sweep]`` table with ``out`` and
    ``csv`` made absolute relative to the file's directory."""
    try:
        import tomllib
    except ImportError:  # pragma: no cover - Python 3.10
        import tomli as tomllib

    path = Path(path)
    try:
        with open(path, "rb") as f:
            cfg = tomllib.load(f)
    except OSError as exc:
        raise error("config", str(path), f"a readable TOML file ({exc.strerror})") from exc
    except UnicodeDecodeError as exc:
        raise error("config", str(path), f"a UTF-8 text file ({exc.reason})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise error("config", str(path), f"valid TOML ({exc})") from exc
    unknown = sorted(set(cfg) - set(_CONFIG_TABLES))
    if unknown:
        raise error(f"config.{unknown[0]}", unknown[0], f"a table of {', '.join(_CONFIG_TABLES)}")
    if "grid" not in cfg and "monte_carlo" not in cfg:
        raise error("config", str(path), "a [grid] or a [monte_carlo] table")
    for table in _CONFIG_TABLES:
        if table in cfg and not isinstance(cfg[table], dict):
            raise error(f"config.{table}", cfg[table], f"a [{table}] table")
    space = {k: cfg[k] for k in ("grid", "monte_carlo") if k in cfg}
    kwargs = dict(cfg.get("simulate", {}))
    if isinstance(kwargs.get("integrator"), list):
        kwargs["integrator"] = tuple(kwargs["integrator"])
    options = dict(cfg.get("sweep", {}))
    unknown = sorted(set(options) - set(_SWEEP_OPTIONS))
    if unknown:
        raise error(f"config.sweep.{unknown[0]}", unknown[0], f"one of {', '.join(_SWEEP_OPTIONS)}")
    types = {"out": str, "csv": str, "workers": int, "chunk_size": int, "progress": bool}
    for key, kind in types.items():
        v = options.get(key)
        if v is not None and (not isinstance(v, kind) or (kind is int and isinstance(v, bool))):
            raise error(f"config.sweep.{key}", v, f"a TOML {kind.__name__}")
    for key in ("out", "csv"):
        if options.get(key) is not None:
            options[key] = str((path.parent / options[key]).resolve())
    return space, kwargs, options
