"""The Gymnasium environment ``pneumri/Track-v0`` (``pneumri.gym``): Gymnasium's own checker,
episodes with random actions, the residual form with zero corrections against the batch
run (bit for bit), the documented reward, seeded resets, the vector form and the
refusals."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest

import pneumri
import pneumri.gym  # registers pneumri/Track-v0
from pneumri.tune import ROBUSTNESS_RANGES

#: The two warnings of Gymnasium's checker the environment keeps on purpose (docs/gym.md):
#: the observation is in SI units and unbounded, the action is a voltage in [0, 10] V.
DOCUMENTED_WARNINGS = (
    "symmetric and normalized space",
    "observation space minimum value is -infinity",
    "observation space maximum value is infinity",
)


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"residual": True},
        {"plant": "high-fidelity"},
        {"plant": "high-fidelity", "residual": True},
    ],
)
def test_gymnasium_check_env_passes(kwargs):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("pneumri/Track-v0", duration=0.5, **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    other = [
        str(w.message) for w in caught if not any(d in str(w.message) for d in DOCUMENTED_WARNINGS)
    ]
    assert other == []


def _episode(env, actions_seed, seed):
    rng = np.random.default_rng(actions_seed)
    env.action_space.seed(actions_seed)
    obs, info = env.reset(seed=seed)
    out = {"obs": [obs], "reward": [], "u": [], "x": [info["x"]]}
    while True:
        a = rng.uniform(env.action_space.low, env.action_space.high)
        obs, reward, terminated, truncated, info = env.step(a)
        assert env.observation_space.contains(obs)
        assert np.isfinite(reward)
        for key, val in (("obs", obs), ("reward", reward), ("u", info["u"]), ("x", info["x"])):
            out[key].append(val)
        if terminated or truncated:
            out["end"] = (terminated, truncated)
            return {k: (np.asarray(v) if k != "end" else v) for k, v in out.items()}


@pytest.mark.parametrize("plant", ["lumped", "high-fidelity"])
def test_an_episode_with_random_actions_runs_and_repeats_with_its_seed(plant):
    env = gymnasium.make("pneumri/Track-v0", plant=plant, duration=1.0)
    a = _episode(env, actions_seed=3, seed=11)
    b = _episode(env, actions_seed=3, seed=11)
    terminated, truncated = a["end"]
    assert terminated != truncated
    if truncated:
        assert len(a["u"]) == 1000
    for key in ("obs", "reward", "u", "x"):
        assert a[key].tobytes() == b[key].tobytes(), key
    assert np.all((a["u"] >= 0) & (a["u"] <= 10))


@pytest.mark.parametrize(
    ("reference", "kwargs"),
    [
        ("sine", {}),
        ("sine", {"controller": "dsc"}),
        ("smooth-square", {"controller": "no-line-compensation", "params": {"L_l": 5.0}}),
        ("sine", {"plant": "high-fidelity", "hifi": {"seed": 1}}),
        ("disturbance", {"duration": 12.0, "model": {"L_l": 11.0}}),
    ],
)
def test_the_residual_zero_reproduces_simulate_bit_for_bit(reference, kwargs):
    res = pneumri.simulate(reference, **kwargs)
    env = gymnasium.make("pneumri/Track-v0", reference=reference, residual=True, **kwargs)
    obs, info = env.reset(seed=0)
    x, u = [info["x"]], []
    assert obs[2] == res.x_d[0]
    while True:
        obs, _, terminated, truncated, info = env.step(np.zeros(1))
        x.append(info["x"])
        u.append(info["u"])
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert len(u) == len(res.u)
    assert np.asarray(u).tobytes() == res.u.tobytes()
    assert np.asarray(x[:-1]).tobytes() == res.x.tobytes()


def test_the_reward_is_the_documented_error_and_command_variation_penalty():
    """Recomputed from the info dict (true x) and an independent sample of the reference."""
    env = gymnasium.make("pneumri/Track-v0", duration=0.3, du_penalty=0.05, error_scale=2e-3)
    env.reset(seed=0)
    _, x_d, _, _ = pneumri.Reference("sine").sample(0.301)
    u_prev = None
    for k, u in enumerate(np.linspace(4.0, 6.5, 300)):
        _, reward, _, _, info = env.step(np.array([u]))
        du = 0.0 if u_prev is None else u - u_prev
        expected = -abs(info["x"] - x_d[k + 1]) / 2e-3 - 0.05 * du**2
        assert reward == pytest.approx(expected, rel=1e-12, abs=1e-15)
        u_prev = u


def test_observation_holds_the_measurement_and_the_reference_preview():
    env = gymnasium.make("pneumri/Track-v0", preview=(0.0, 0.005, 0.1), duration=0.2)
    obs, _ = env.reset(seed=0)
    _, x_d, dx_d, ddx_d = pneumri.Reference("sine").sample(0.5)
    plant = pneumri.Plant(state0=(x_d[0], 0.0, *(2 * (pneumri.PlantParams().rest_pressure(),))))
    assert tuple(obs[:2]) == plant.measure()
    for k in range(20):
        assert obs[2:5].tolist() == [x_d[k], dx_d[k], ddx_d[k]]
        assert obs[5:].tolist() == [x_d[k], x_d[k + 5], x_d[k + 100]]
        obs, *_ = env.step(np.array([5.2]))
        assert tuple(obs[:2]) == plant.step(5.2)


def test_an_end_stop_terminates_the_episode():
    env = gymnasium.make("pneumri/Track-v0")
    env.reset(seed=0)
    for _ in range(10_000):
        _, _, terminated, truncated, info = env.step(np.array([10.0]))
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["x"] == pytest.approx(0.5 * pneumri.PlantParams().L_c)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.unwrapped.step(np.array([5.0]))


def test_actions_outside_the_space_are_clipped_and_non_finite_ones_refused():
    env = gymnasium.make("pneumri/Track-v0").unwrapped
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([25.0]))
    assert info["u"] == 10.0
    with pytest.raises(pneumri.ParameterError) as exc:
        env.step(np.array([np.nan]))
    assert exc.value.field == "action"
    env = gymnasium.make("pneumri/Track-v0", residual=True, residual_range=1.0).unwrapped
    assert env.action_space.high[0] == 1.0


def test_seeded_resets_draw_the_sensor_noise_and_the_plant():
    env = gymnasium.make("pneumri/Track-v0", plant="high-fidelity", randomize_plant=True)
    first = [env.reset(seed=s) for s in (1, 1, 2)]
    obs = [o for o, _ in first]
    assert obs[0].tobytes() == obs[1].tobytes()
    assert obs[0][:2].tobytes() != obs[2][:2].tobytes()  # other noise
    truths = []
    for s in (1, 1, 2):
        env.reset(seed=s)
        truths.append(env.unwrapped.truth.to_dict())
    assert truths[0] == truths[1] != truths[2]
    for name, (lo, hi) in ROBUSTNESS_RANGES.items():
        assert lo <= truths[2][name] <= hi
    nominal = pneumri.PlantParams().to_dict()
    assert {k for k in nominal if nominal[k] != truths[2][k]} <= set(ROBUSTNESS_RANGES)
    # A seed given in hifi fixes the noise of every episode.
    env = gymnasium.make("pneumri/Track-v0", plant="high-fidelity", hifi={"seed": 5})
    a, _ = env.reset(seed=1)
    b, _ = env.reset(seed=2)
    assert a.tobytes() == b.tobytes()


def test_the_vector_form_steps_many_environments_as_the_single_ones():
    n = 3
    venv = gymnasium.make_vec(
        "pneumri/Track-v0",
        num_envs=n,
        vectorization_mode="sync",
        plant="high-fidelity",
        duration=0.2,
    )
    obs, _ = venv.reset(seed=[10, 11, 12])
    singles = [
        gymnasium.make("pneumri/Track-v0", plant="high-fidelity", duration=0.2) for _ in range(n)
    ]
    single_obs = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs, np.stack(single_obs))
    actions = np.linspace(4.5, 5.5, n).reshape(n, 1)
    for _ in range(50):
        obs, rewards, *_ = venv.step(actions)
        for i, e in enumerate(singles):
            o, r, *_ = e.step(actions[i])
            assert o.tobytes() == obs[i].tobytes() and r == rewards[i]
    venv.close()


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"plant": "rig"}, "plant"),
        ({"controller": "pid"}, "controller"),
        ({"reference": "ramp"}, "reference"),
        ({"residual": 1}, "residual"),
        ({"hifi": {"n_segments": 10}}, "hifi"),
        ({"preview": (0.01, -1.0)}, "preview[1]"),
        ({"du_penalty": -1.0}, "du_penalty"),
        ({"error_scale": 0.0}, "error_scale"),
        ({"residual_range": 20.0}, "residual_range"),
        ({"params": {"m": -1.0}}, "m"),
        ({"gains": {"k1": 1.0}}, "k1"),
        ({"observer_init": 1e5}, "observer_init"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_arguments_are_refused_naming_the_field(kwargs, field):
    with pytest.raises(pneumri.ParameterError) as exc:
        gymnasium.make("pneumri/Track-v0", **kwargs)
    assert field in exc.value.field
