"""Gains files: the JSON ``pneumri tune --out`` writes and ``pneumri simulate --gains FILE``,
:func:`load_gains` (for ``pneumri.Controller`` and ``pneumri.simulate``) and the C ABI's
``pneu_config_load_gains`` read.

The file names the law its gains are for::

    {"controller": "line-preview", "gains": {"kp": 150.0, ...}, ...}

``controller`` is one of :data:`pneumri.CONTROLLER_NAMES`; ``gains`` holds fields of that
law's gains (:class:`pneumri.LinePreviewGains` for ``"line-preview"``,
:class:`pneumri.DscGains` for ``"dsc"`` and ``"no-line-compensation"``), the others keep
their defaults; a field the law does not have is refused by name (the core's rule,
``gains_for``). Other top-level entries (``tune``'s scores) are informative and ignored.
A plain object of fields (the format of earlier versions) is read as the gains of the
``controller`` the caller names."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any, NamedTuple

from . import _core
from ._core import DscGains, LinePreviewGains
from .validation import error

#: The top-level entries :func:`load_gains` reads (others are ignored by every reader).
GAINS_FILE_KEYS = ("controller", "gains")


class GainsFile(NamedTuple):
    """A gains file's law and gains: pass both on, e.g.
    ``pneumri.Controller(gains=f.gains, controller=f.controller)``."""

    controller: str
    gains: DscGains | LinePreviewGains


def gains_document(controller: str, gains: DscGains | LinePreviewGains, **info: Any) -> dict:
    """The JSON object of a gains file for ``gains`` of ``controller`` (every field), with
    ``info`` (e.g. scores) after them."""
    checked = _core.gains_for(controller, gains)
    return {"controller": controller, "gains": checked.to_dict(), **info}


def save_gains(path: str | os.PathLike, controller: str, gains, **info: Any) -> None:
    """Writes the gains file of ``gains`` of ``controller`` (:func:`gains_document`)."""
    with open(os.fspath(path), "w", encoding="utf-8") as f:
        json.dump(gains_document(controller, gains, **info), f, indent=2)
        f.write("\n")


def load_gains(path: str | os.PathLike, controller: str | None = None) -> GainsFile:
    """The law and gains of a gains file. ``controller``, when given, must be the file's
    law (a mismatch is refused, naming both); it is required for a plain object of fields,
    which does not name its law. Problems are a :class:`pneumri.ParameterError` naming the
    entry."""
    p = os.fspath(path)
    if not os.path.isfile(p):
        raise error("gains", p, "an existing JSON gains file (pneumri tune --out)")
    try:
        with open(p, encoding="utf-8") as f:
            data = json.load(f)
    except json.JSONDecodeError as exc:
        raise error("gains", p, f"a JSON file ({exc})") from None
    except UnicodeDecodeError:
        raise error("gains", p, "a JSON text file (UTF-8)") from None
    return gains_from_document(data, controller, source=p)


def gains_from_document(data: Any, controller: str | None = None, source: str = "gains"):
    """:func:`load_gains` of an already parsed JSON object."""
    if controller is not None and controller not in _core.CONTROLLER_NAMES:
        raise error("controller", controller, "one of " + ", ".join(_core.CONTROLLER_NAMES))
    if not isinstance(data, Mapping):
        raise error("gains", source, 'a JSON object {"controller": NAME, "gains": {...}}')
    if "gains" in data or "controller" in data:
        law = data.get("controller")
        if not isinstance(law, str) or law not in _core.CONTROLLER_NAMES:
            raise error("gains.controller", law, "one of " + ", ".join(_core.CONTROLLER_NAMES))
        if controller is not None and controller != law:
            raise error(
                "controller",
                controller,
                f"{law}, the law the gains file {source} is for (or a gains file for {controller})",
            )
        fields = data.get("gains")
        if not isinstance(fields, Mapping):
            raise error("gains.gains", fields, f"a JSON object of {law} gain fields")
    else:
        if controller is None:
            raise error(
                "gains",
                source,
                'a gains file naming its law ({"controller": NAME, "gains": {...}}), or '
                "the controller given with a plain object of fields",
            )
        law, fields = controller, data
    for k, v in fields.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise error(f"gains.{k}", v, "a number")
    return GainsFile(law, _core.gains_for(law, {str(k): float(v) for k, v in fields.items()}))
