"""Identification's memory is linear in the log's length (issue 28: a 300 s closed-loop
log allocated a dense 599,500 x 1,201 matrix, memory growing with the square of the
log). The peak of Python-side allocations (tracemalloc: numpy's arrays) of a fit of a
log 4x longer must grow about 4x, not 16x. No wall-clock assertion."""

from __future__ import annotations

import tracemalloc
import warnings

import pytest

import pneumri

pytest.importorskip("scipy")


def _peak(duration: float) -> int:
    ex = pneumri.excitation("closed-loop", duration=duration, seed=1)
    log = pneumri.simulate_log(ex, seed=2)
    tracemalloc.start()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                pneumri.identify(log, fields=["b", "F_f"], max_nfev=2, workers=2)
            except pneumri.ParameterError:
                pass  # a refusal after the fit still ran the fit
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_fit_memory_grows_linearly_with_the_log():
    _peak(4.0)  # the imports of a first fit (scipy.optimize, ...) are not the fit's
    short, long = _peak(8.0), _peak(32.0)
    ratio = long / short
    # linear: 4; quadratic (a dense matrix over all windows): 16
    assert ratio < 6.5, f"peak {short} -> {long} bytes, ratio {ratio:.2f}"
