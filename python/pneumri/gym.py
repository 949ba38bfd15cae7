"""A Gymnasium environment over the step API (``pip install 'pneumri[gym]'``).

``import pneumri.gym`` registers ``pneumri/Track-v0``::

    import gymnasium
    import pneumri.gym

    env = gymnasium.make("pneumri/Track-v0", plant="high-fidelity", reference="sine")
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

One environment step is one control period (``dt``, 1 ms by default) of the loop that
:func:`pneumri.simulate` runs, in the same order: the plant's sensors are read, the command
is chosen, the plant integrates one period with it held.

**Observation** (``float64``, SI units, unscaled): ``[x, p_v, x_d, dx_d, ddx_d,
x_d(t + h_1), ..., x_d(t + h_n)]``: the measured position (m, with the high-fidelity
plant's sensor noise and quantisation, and the ``"disturbance"`` reference's sensor step),
the measured valve pressure (Pa), the reference and its two derivatives at the current
instant, and the reference previewed ``preview = (h_1, ..., h_n)`` seconds ahead (held at
its last sample past the end).

**Action**: the valve voltage ``u`` in ``[0, 10]`` V, or with ``residual=True`` a
correction in ``[-residual_range, residual_range]`` V added to the command of the default
controller (``controller``, ``gains``, ``model``), the sum clipped to ``[0, 10]`` V. A
finite action outside the action space is clipped to it; a non-finite one is refused.

**Reward** of the step from ``t_k`` to ``t_{k+1}``::

    r = -|x(t_{k+1}) - x_d(t_{k+1})| / error_scale - du_penalty ((u_k - u_{k-1}) / 1 V)^2

with the true position ``x``, ``error_scale = 1e-3`` m (the error in mm) and ``du_penalty =
0.01`` by default; ``u_{-1} = u_0`` (no penalty on the first command). The applied ``u_k``
is the clipped total command.

**Episodes** end ``terminated`` when the piston reaches an end stop (``|x| = L_c/2``, true
position) and ``truncated`` at the reference's end (``duration``, default the reference's
run length: 10 s for ``"sine"``, 10000 steps).

**Resets** start the piston at rest at ``x_d(0)`` with both pressures at the rest pressure
(the start of :func:`pneumri.simulate`). ``reset(seed=...)`` seeds the episode: on the
high-fidelity plant the sensor noise's seed is drawn from the environment's generator
unless ``hifi`` gives a ``"seed"`` (then every episode uses it); with
``randomize_plant=True`` the true ``b``, ``F_f``, ``d_f`` and ``p_b`` are drawn uniformly
from the benchmark's envelope :data:`pneumri.tune.ROBUSTNESS_RANGES` (the controller's model
stays ``model``, or the nominal ``params`` when ``model`` is None).

With ``residual=True`` and zero actions an episode reproduces :func:`pneumri.simulate` of
the same arguments bit for bit (``tests/test_gym.py``). ``gymnasium.make_vec("pneumri/Track-v0",
num_envs=n, vectorization_mode="sync")`` steps ``n`` environments at once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from . import _core
from ._ahead import reference_ahead
from ._api import Reference
from ._core import DscGains, LinePreviewGains, PlantParams
from .scenarios import DT, OBSERVER_INIT
from .tune.held_out import ROBUSTNESS_RANGES
from .validation import (
    controller_model,
    error,
    hifi_options,
    plant_params_arg,
    real,
    real_where,
)

__all__ = ["ENV_ID", "TrackEnv"]

#: The registered id.
ENV_ID = "pneumri/Track-v0"

#: Number of leading observation entries before the preview: x, p_v, x_d, dx_d, ddx_d.
_HEAD = 5


class TrackEnv(gymnasium.Env):
    """Position tracking on the lumped or the high-fidelity plant (module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        plant: str = "lumped",
        reference: str | Reference = "sine",
        params: PlantParams | Mapping[str, float] | None = None,
        residual: bool = False,
        *,
        controller: str = _core.DEFAULT_CONTROLLER,
        gains: DscGains | LinePreviewGains | Mapping[str, float] | None = None,
        model: PlantParams | Mapping[str, float] | None = None,
        hifi: Mapping[str, float] | None = None,
        duration: float | None = None,
        dt: float = DT,
        preview: Sequence[float] = (0.01, 0.02, 0.05),
        du_penalty: float = 0.01,
        error_scale: float = 1e-3,
        residual_range: float = 5.0,
        randomize_plant: bool = False,
        observer_init: float = OBSERVER_INIT,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise error("render_mode", render_mode, "None (the environment does not render)")
        if not isinstance(plant, str) or plant not in _core.PLANT_NAMES:
            raise error("plant", plant, f"one of {', '.join(_core.PLANT_NAMES)}")
        if not isinstance(controller, str) or controller not in _core.CONTROLLER_NAMES:
            raise error("controller", controller, f"one of {', '.join(_core.CONTROLLER_NAMES)}")
        for name, flag in (("residual", residual), ("randomize_plant", randomize_plant)):
            if not isinstance(flag, (bool, np.bool_)):
                raise error(name, flag, "True or False")
        if isinstance(reference, str):
            reference = Reference(reference)
        elif not isinstance(reference, Reference):
            raise error(
                "reference", type(reference).__name__, "a reference name or a pneumri.Reference"
            )
        self.plant_name = plant
        self.controller_name = controller
        self.residual = bool(residual)
        self.randomize_plant = bool(randomize_plant)
        self.params = plant_params_arg("params", params) or PlantParams()
        self.model = controller_model(model, self.params)
        self.hifi = hifi_options(hifi)
        if self.hifi is not None and plant != "high-fidelity":
            raise error("hifi", hifi, "None unless plant='high-fidelity'")
        if isinstance(gains, Mapping):
            gains = _core.gains_for(controller, dict(gains))
        self.gains = gains
        self.dt = real_where("dt", dt, lambda v: 0 < v <= 0.01, "a control period in (0, 0.01] s")
        self.du_penalty = real_where(
            "du_penalty", du_penalty, lambda v: v >= 0, "a penalty weight >= 0"
        )
        self.error_scale = real_where(
            "error_scale", error_scale, lambda v: v > 0, "an error scale > 0, m"
        )
        self.residual_range = real_where(
            "residual_range", residual_range, lambda v: 0 < v <= 10, "a range in (0, 10] V"
        )
        self.observer_init = real("observer_init", observer_init)
        if isinstance(preview, (str, bytes)) or not isinstance(preview, Sequence):
            raise error("preview", preview, "a sequence of preview times >= 0, s")
        self.preview = tuple(
            real_where(f"preview[{i}]", h, lambda v: 0 <= v <= 10, "a preview time in [0, 10] s")
            for i, h in enumerate(preview)
        )
        self._offsets = np.array([round(h / self.dt) for h in self.preview], dtype=np.int64)
        if reference._dt is not None and abs(reference._dt - self.dt) > 1e-9 * self.dt:
            raise error(
                "reference",
                f"sampled every {reference._dt} s",
                f"samples at the control period dt = {self.dt} s",
            )
        self.steps = len(reference.sample(duration, self.dt)[0])
        if self.steps < 1:
            raise error("duration", duration, "a run of at least one control period")
        self.reference = reference
        self._sensor_step = reference.sensor_step
        # A controller built once checks the arguments now (the model, the gains, dt); each
        # reset builds a fresh one.
        self._make_controller()
        # The default controller reads the reference ahead (as simulate does); the arrays
        # reach past the preview and the observation's horizon.
        self._ahead = self._ctrl.preview_steps
        reach = max(int(self._offsets.max(initial=0)), max(self._ahead or (0,)))
        self._ref = self._reference_arrays(reference, self.steps + 1 + reach)
        self._make_plant(self.params, None)
        self.observation_space = spaces.Box(
            -np.inf, np.inf, shape=(_HEAD + len(self.preview),), dtype=np.float64
        )
        if self.residual:
            r = self.residual_range
            self.action_space = spaces.Box(-r, r, shape=(1,), dtype=np.float64)
        else:
            self.action_space = spaces.Box(0.0, 10.0, shape=(1,), dtype=np.float64)
        self._k = 0
        self._u_prev: float | None = None
        self._done = True

    def _reference_arrays(self, reference: Reference, n: int):
        """``(x_d, dx_d, ddx_d)`` at ``n`` instants (sampled arrays held past their end)."""
        if reference._arrays is None:
            return _core.reference_samples(reference.name, n, self.dt)
        out = []
        for a in reference._arrays:
            a = a[:n]
            out.append(np.concatenate([a, np.full(n - a.size, a[-1])]) if a.size < n else a)
        return tuple(out)

    def _make_controller(self) -> None:
        kwargs: dict[str, Any] = {"controller": self.controller_name, "dt": self.dt}
        if self.controller_name == "dsc":
            kwargs["observer_init"] = self.observer_init
        elif self.observer_init != OBSERVER_INIT:
            raise error(
                "observer_init",
                self.observer_init,
                f"the default {OBSERVER_INIT} (only the dsc controller has an observer)",
            )
        model = self.model if self.model is not None else self.params
        self._ctrl = _core.Controller(model, self.gains, **kwargs)

    def _make_plant(self, truth: PlantParams, seed: int | None) -> None:
        hifi = None
        if self.plant_name == "high-fidelity":
            hifi = dict(self.hifi or {})
            if seed is not None and "seed" not in hifi:
                hifi["seed"] = float(seed)
        rest = truth.rest_pressure()
        self.truth = truth
        self._plant = _core.Plant(
            truth,
            (float(self._ref[0][0]), 0.0, rest, rest),
            dt=self.dt,
            plant=self.plant_name,
            hifi=hifi,
        )

    def _read(self) -> tuple[float, float]:
        """The sensors, with the reference's sensor step (as the batch run applies it)."""
        x, p_v = self._plant.measure()
        return self._offset(x), p_v

    def _offset(self, x: float) -> float:
        step = self._sensor_step
        if step is not None:
            t, eps = self._k * self.dt, 1e-9 * self.dt
            if step[0] - eps <= t < step[1] - eps:
                return x + step[2]
        return x

    def _observation(self) -> np.ndarray:
        k = self._k
        x_d, dx_d, ddx_d = self._ref
        obs = np.empty(_HEAD + len(self.preview), dtype=np.float64)
        obs[0], obs[1] = self._x_meas, self._p_meas
        obs[2], obs[3], obs[4] = x_d[k], dx_d[k], ddx_d[k]
        obs[_HEAD:] = x_d[k + self._offsets]
        return obs

    def _info(self) -> dict[str, Any]:
        x, v, p_a, p_l = self._plant.state
        k = self._k
        return {
            "t": k * self.dt,
            "x": x,
            "v": v,
            "p_a": p_a,
            "p_l": p_l,
            "x_d": float(self._ref[0][k]),
            "error": x - float(self._ref[0][k]),
            "u": self._u_prev,
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Starts an episode (``options`` is not used: None or an empty dict)."""
        super().reset(seed=seed)
        if options:
            raise error("options", options, "None (reset takes no options)")
        truth = self.params
        if self.randomize_plant:
            draw = {
                k: float(self.np_random.uniform(lo, hi))
                for k, (lo, hi) in ROBUSTNESS_RANGES.items()
            }
            truth = self.params.replace(**draw)
        noise_seed = int(self.np_random.integers(0, 2**53))
        self._make_plant(truth, noise_seed)
        self._make_controller()
        self._k = 0
        self._u_prev = None
        self._done = False
        self._x_meas, self._p_meas = self._read()
        return self._observation(), self._info()

    def step(self, action):
        if self._done:
            raise gymnasium.error.ResetNeeded("call reset() before step() (the episode ended)")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.size != 1 or not math.isfinite(a[0]):
            raise error("action", action, f"one finite value in {self.action_space}")
        lo, hi = float(self.action_space.low[0]), float(self.action_space.high[0])
        a0 = min(max(float(a[0]), lo), hi)
        k = self._k
        if self.residual:
            x_d, dx_d, ddx_d = self._ref
            p = self._p_meas
            if self._ctrl.measures != "p_v":
                p = self._plant.state[2]  # the comparison law measures p_a at the cylinder
            ahead = reference_ahead(self._ctrl, x_d, dx_d, ddx_d, k)
            u = self._ctrl.step(self._x_meas, p, x_d[k], dx_d[k], ddx_d[k], ahead=ahead)
            u = min(max(u + a0, 0.0), 10.0)
        else:
            u = a0
        x_meas, self._p_meas = self._plant.step(u)
        self._k = k + 1
        self._x_meas = self._offset(x_meas)
        du = 0.0 if self._u_prev is None else u - self._u_prev
        self._u_prev = u
        x = self._plant.state[0]
        err = x - float(self._ref[0][k + 1])
        reward = -abs(err) / self.error_scale - self.du_penalty * du * du
        terminated = abs(x) >= 0.5 * self.truth.L_c
        truncated = self._k >= self.steps and not terminated
        self._done = terminated or truncated
        return self._observation(), float(reward), bool(terminated), bool(truncated), self._info()


def _register() -> None:
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="pneumri.gym:TrackEnv")


_register()
