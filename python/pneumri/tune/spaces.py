"""The search spaces of the tuner (one per controller and law) and the robustness
corners the shipped defaults were tuned on (:func:`training_plants`)."""

from __future__ import annotations

from .._core import PlantParams

#: The paper's law: its twelve DSC gains and their ranges (log-uniform unless the lower
#: bound is 0); the default ``space`` of :func:`tune` (``pneumri tune --paper-law``).
PAPER_LAW_SPACE: dict[str, tuple[float, float]] = {
    "k1": (10.0, 400.0),
    "k2": (5.0, 1000.0),
    "h1": (5.0, 100.0),
    "k3": (5.0, 1000.0),
    "k4": (5.0, 1000.0),
    "tau1": (3e-4, 0.03),
    "tau2": (3e-4, 0.03),
    "tau3": (3e-4, 0.03),
    "gamma1": (1.0, 3000.0),
    "gamma2": (1.0, 3000.0),
    "gamma3": (1.0, 3000.0),
    "omega_v": (200.0, 10000.0),
}


#: The DSC's space, where its shipped default gains were searched: the paper law's gains
#: (:data:`PAPER_LAW_SPACE`) plus the desired-compensation extension (friction_ref,
#: friction_lead); ``pneumri tune``'s default.
DSC_SPACE: dict[str, tuple[float, float]] = {
    **PAPER_LAW_SPACE,
    "friction_ref": (0.0, 1.0),
    "friction_lead": (0.0, 0.1),
}


#: The DSC's line extensions' ranges, added to :data:`DSC_SPACE` by ``pneumri tune
#: --line-extensions`` (the two-plant preset was found with these, k2 down to 5 and
#: friction_lead up to 0.2 s). Not the line-preview controller's space
#: (:data:`LINE_PREVIEW_SPACE`).
DSC_LINE_EXTENSIONS_SPACE: dict[str, tuple[float, float]] = {
    "k2": (5.0, 1000.0),
    "friction_lead": (0.0, 0.2),
    "ref_lead": (0.0, 0.1),
    "obs_injection": (0.0, 2000.0),
}


#: The line-preview controller's search space (``controller="line-preview"``): the ranges
#: its shipped defaults were searched in (with the nominal plant on both plants at the
#: targets of docs/scenarios.md).
LINE_PREVIEW_SPACE: dict[str, tuple[float, float]] = {
    "preview": (0.0, 0.09),
    "preview_lag": (0.0, 0.06),
    "pv_filter": (15.0, 300.0),
    "friction_preview": (0.0, 0.06),
    "friction_width": (3e-4, 0.02),
    "impedance": (0.4, 1.5),
    "flow_ff": (0.0, 2.5),
    "kp": (30.0, 800.0),
    "kd": (1.0, 50.0),
    "ki": (0.5, 2000.0),
    "omega_v": (50.0, 1500.0),
    "est_delay": (0.02, 0.05),
    "est_bandwidth": (3.0, 40.0),
    "est_memory": (0.5, 30.0),
    "est_v_min": (0.001, 0.02),
}


#: The robustness corners the shipped defaults were tuned on (true b, F_f, d_f, p_b), for
#: the default plant. Low-damping corners (small b and F_f) are where aggressive gains
#: lose stability; high-friction ones are where the reversal errors grow.
DEFAULT_CORNERS: tuple[dict[str, float], ...] = (
    {"b": 0.5, "F_f": 0.2, "d_f": -3.0, "p_b": 3.3e5},
    {"b": 0.5, "F_f": 0.2, "d_f": 3.0, "p_b": 2.6e5},
    {"b": 15.0, "F_f": 4.5, "d_f": 3.0, "p_b": 3.4e5},
    {"b": 2.0, "F_f": 4.5, "d_f": -4.0, "p_b": 2.6e5},
    {"b": 15.0, "F_f": 0.2, "d_f": 0.0, "p_b": 3.0e5},
    {"b": 7.0, "F_f": 2.5, "d_f": -5.0, "p_b": 3.5e5},
    {"b": 7.0, "F_f": 1.0, "d_f": 5.0, "p_b": 2.5e5},
    {"b": 0.8, "F_f": 0.05, "d_f": 3.5, "p_b": 3.1e5},
    {"b": 1.4, "F_f": 0.05, "d_f": -2.0, "p_b": 3.25e5},
)


def training_plants(params: PlantParams | None = None) -> list[PlantParams]:
    """The nominal plant and its robustness corners. For a plant other than the default,
    the corners' b, F_f and p_b are scaled by the plant's own values relative to the
    defaults (d_f is an offset), so a user's rig gets corners around its own values."""
    params = params or PlantParams()
    ref = PlantParams()
    scale = {k: getattr(params, k) / getattr(ref, k) for k in ("b", "F_f", "p_b")}
    plants = [params]
    for c in DEFAULT_CORNERS:
        plants.append(
            params.replace(
                b=c["b"] * scale["b"],
                F_f=c["F_f"] * scale["F_f"],
                d_f=params.d_f - ref.d_f + c["d_f"],
                p_b=c["p_b"] * scale["p_b"],
            )
        )
    return plants
