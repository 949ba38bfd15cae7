"""The statistics of a fit: covariances of the estimates (white and window-clustered),
standard errors, and the refusals of fields that a log does not determine (a weak
Jacobian column, or a correlation beyond ``max_corr`` with another field)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..validation import (
    error,
)


def _check_corr(f, i, names, cov, max_corr, value, result) -> None:
    """Refuses field ``i`` when its estimate is correlated beyond ``max_corr`` with an
    earlier field's (the pair is then determined only as a combination)."""
    d = np.sqrt(np.abs(np.diag(cov[: len(names), : len(names)])))
    for j in range(i):
        if not (np.isfinite(d[i]) and np.isfinite(d[j]) and d[i] > 0 and d[j] > 0):
            continue
        c = abs(float(cov[i, j])) / (d[i] * d[j])
        if c > max_corr:
            err = error(
                f,
                value,
                f"a field the log determines apart from the others: its estimate is {c:.4f} "
                f"correlated with {names[j]}'s (limit max_corr = {max_corr:g}), so the log "
                "sets only a combination of the two; fit one of them with the other known"
                + (
                    " (L_l also sets V_l = A_l L_l, and a pressure response sees A_max / V_l)"
                    if {f, names[j]} == {"A_max", "L_l"}
                    else ""
                ),
            )
            if result is not None:
                err.result = result
            raise err


def _pct(rel: float) -> str:
    return "unbounded" if not math.isfinite(rel) else f"{rel * 100:.3g} %"


def _why(
    f: str,
    JtJ: np.ndarray,
    i: int,
    names: list[str],
    inadequate: Sequence[str] = (),
    plant: str = "lumped",
) -> str:
    """Why a field is not determined: a column nearly parallel to another field's (the
    largest cosine between the Jacobian's columns), a model that does not explain the log
    (``inadequate``: the channels of the fit's :class:`ModelInadequacyWarning`, their
    errors far above their noise, which inflate every standard error whatever the
    excitation), or a weak column (then more excitation helps)."""
    diag = np.diag(JtJ)
    best, other = 0.0, None
    for j in range(len(names)):
        if j != i and diag[i] > 0 and diag[j] > 0:
            c = abs(float(JtJ[i, j])) / math.sqrt(diag[i] * diag[j])
            if c > best:
                best, other = c, names[j]
    if other is not None and best > 0.99:
        return (
            f"its effect on the log is {best:.4f} correlated with {other}'s (fit one of "
            "them, or log what tells them apart)"
        )
    if inadequate:
        cure = (
            "a long line has pressure waves and a delay the lumped model lacks: identify "
            "the friction on a short line or with a pressure sensor at the cylinder port "
            "(docs/identification.md)"
            if plant == "lumped"
            else "check the log's units, the fixed fields and the plant's options"
        )
        return (
            f"the {plant} model does not explain this log (it leaves "
            f"{', '.join(inadequate)}: see the ModelInadequacyWarning), so its errors, not "
            f"the excitation, set this standard error; {cure}"
        )
    if f in ("V_a0", "L_l", "m", "A_a"):
        return (
            "it changes the predictions too little over this log (the lumped chamber "
            "follows the line within a millisecond); log p_a, or fix it from a drawing"
        )
    return "it changes the predictions too little over this log (excite it more)"


def _cov(JtJ: np.ndarray, s2: float) -> np.ndarray:
    """``s2 (J^T J)^-1`` by eigendecomposition; directions of a (numerically) null space
    make every field with a component in them unbounded (inf)."""
    w, V = np.linalg.eigh(0.5 * (JtJ + JtJ.T))
    tol = max(float(w.max()), 0.0) * 1e-12 if w.size else 0.0
    ok = w > tol
    cov = (V[:, ok] / w[ok]) @ V[:, ok].T
    if np.any(~ok):
        bad = np.any(np.abs(V[:, ~ok]) > 1e-6, axis=1)
        cov[bad, :] = np.inf
        cov[:, bad] = np.inf
    return s2 * cov


class _Blocks:
    """The normal equations of a fit in (fields, one start offset per window), kept in
    blocks so that memory and time stay linear in the log's length: the offset of window
    ``w`` moves only window ``w``'s residuals, so its Jacobian column is the vector ``d``
    restricted to the window's rows, ``J^T J`` is an arrow (fields block ``A``, coupling
    ``C``, diagonal ``D``), and the fields' covariance needs only the Schur complement
    ``S = A - C D^-1 C^T`` (``g x g``), never the ``(g + n_w)``-square matrix or a dense
    Jacobian over all windows.

    ``Jg``: the fields' Jacobian columns (rows x g); ``d``: the offsets' derivative per
    row (None without offsets); ``labels``: each row's window."""

    def __init__(self, Jg: np.ndarray, d: np.ndarray | None, labels: np.ndarray, nw: int):
        self.Jg = np.asarray(Jg, dtype=float)
        self.labels = labels
        self.nw = nw
        self.A = self.Jg.T @ self.Jg
        g = self.Jg.shape[1]
        if d is None:
            self.d = None
            self.C = np.zeros((g, 0))
            self.D = np.zeros(0)
            self.S = self.A
            return
        self.d = np.asarray(d, dtype=float)
        self.C = np.stack(
            [np.bincount(labels, self.Jg[:, i] * self.d, minlength=nw) for i in range(g)]
        ).reshape(g, nw)
        self.D = np.bincount(labels, self.d * self.d, minlength=nw)
        inv = np.divide(1.0, self.D, out=np.zeros(nw), where=self.D > 0)
        self.S = self.A - (self.C * inv) @ self.C.T

    @property
    def JtJ(self) -> np.ndarray:
        """The fields' block of ``J^T J`` (for the weak-column and parallel-column
        diagnostics of :func:`_why`)."""
        return self.A

    def cov(self, s2: float) -> np.ndarray:
        """The fields' block of ``s2 (J^T J)^-1``: ``s2 S^-1``."""
        return _cov(self.S, s2)

    def cluster_cov(self, res: np.ndarray, s2: float) -> np.ndarray:
        """The window-clustered ("sandwich") covariance of the fields, the ``(fields,
        fields)`` block of ``B M B`` with ``B = (J^T J)^-1``, ``M = sum_w g_w g_w^T``,
        ``g_w = J_w^T r_w`` the gradient of window ``w``'s residuals: residuals correlated
        within a window (start-state errors, quantisation) count once per window, not once
        per sample; never smaller than the white-residual covariance ``s2 S^-1``. By the
        block inverse, that block is ``S^-1 H^T H S^-1`` with ``H = G_f - diag(G_d / D)
        C^T`` (``G_f``, ``G_d``: the windows' gradients in the fields and in their own
        offsets): ``n_w x g``."""
        white = self.cov(s2)
        g = self.Jg.shape[1]
        Gf = np.stack(
            [np.bincount(self.labels, self.Jg[:, i] * res, minlength=self.nw) for i in range(g)],
            axis=1,
        ).reshape(self.nw, g)
        H = Gf
        if self.d is not None:
            Gd = np.bincount(self.labels, self.d * res, minlength=self.nw)
            ratio = np.divide(Gd, self.D, out=np.zeros(self.nw), where=self.D > 0)
            H = Gf - ratio[:, None] * self.C.T
        B = _cov(self.S, 1.0)
        if not np.all(np.isfinite(B)):
            return white
        cov = B @ (H.T @ H) @ B
        # never claim more than the white estimate
        dg = np.maximum(np.abs(np.diag(cov)), np.abs(np.diag(white)))
        scale = np.sqrt(dg / np.maximum(np.abs(np.diag(cov)), 1e-300))
        return cov * np.outer(scale, scale)


def _se(JtJ: np.ndarray, s: float) -> np.ndarray:
    c = np.diag(_cov(JtJ, s * s))
    return np.sqrt(np.where(np.isfinite(c), np.abs(c), np.inf))
