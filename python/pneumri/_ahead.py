"""The reference ahead for a controller's step, from sampled reference arrays (the loops of
this package that know their reference: commissioning, rehearsals, the gym)."""

from __future__ import annotations

from typing import Any


def reference_ahead(ctl: Any, x_d, dx_d, ddx_d, k: int):
    """``Controller.step``'s ``ahead`` at sample ``k`` of the arrays ``(x_d, dx_d,
    ddx_d)``: the samples ``ctl.preview_steps`` later (the last sample held past the end,
    as a sampled reference is in ``simulate``), or None for a law that does not preview
    the reference."""
    steps = ctl.preview_steps
    if steps is None:
        return None
    last = len(x_d) - 1
    return tuple(
        (float(x_d[i]), float(dx_d[i]), float(ddx_d[i])) for i in (min(k + n, last) for n in steps)
    )
