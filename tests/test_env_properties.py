"""Property-based tests over the envs' public inputs (issue 13, "nothing silently wrong").

Whatever a user passes, the only allowed outcomes are a valid step (finite healths, observations
and state inside their spaces, an allocation on the simplex) or a ``ValueError``/``TypeError``
whose message names the argument or the agent at fault. Long random episodes, up to the distance
bound and the steepest severity, stay finite and end within ``max_cycles``.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from uav_fleet_env import UAVFleetAllocationEnv, uav_fleet_v0
from uav_fleet_env.allocation import weights_to_allocation
from uav_fleet_env.checks import RENDER_MODES
from uav_fleet_env.core import DegradationParams, MissionParams
from uav_fleet_env.core.params import MAX_DISTANCE, MAX_WEAR_RATE, MIN_WEAR_RATE

FAST = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])

# -- values of every type ----------------------------------------------------------------------

_DTYPES = st.one_of(
    hnp.integer_dtypes(),
    hnp.unsigned_integer_dtypes(),
    hnp.floating_dtypes(),
    hnp.boolean_dtypes(),
    hnp.complex_number_dtypes(),
    hnp.byte_string_dtypes(max_len=3),
    hnp.unicode_string_dtypes(max_len=3),
    hnp.datetime64_dtypes(),
)
_ARRAYS = hnp.arrays(_DTYPES, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=2))
_SCALARS = st.one_of(
    st.floats(),
    st.floats(0.0, 1e308),
    st.integers(-(2**70), 2**70),
    st.booleans(),
    st.text(max_size=3),
    st.binary(max_size=3),
    st.none(),
    st.complex_numbers(max_magnitude=1e3),
    st.fractions(),
    st.just(object()),
)
ANY_VALUE = st.one_of(
    _SCALARS,
    _ARRAYS,
    st.recursive(_SCALARS, lambda inner: st.lists(inner, max_size=3), max_leaves=4),
    st.dictionaries(st.text(max_size=2), _SCALARS, max_size=2),
    st.tuples(_SCALARS, _SCALARS),
)
"""Anything a user might pass where one value is expected."""


def _one_weight(value) -> float | None:
    """The share weight ``value`` stands for, or None where it must be refused (the spec: one
    real number (an int, a float, a Fraction), not a bool, finite and >= 0, alone or in any
    container holding exactly one)."""
    if isinstance(value, bool | np.bool_):
        return None
    if isinstance(value, numbers.Real):
        try:
            w = float(value)
        except OverflowError:
            return None
        return w if math.isfinite(w) and w >= 0 else None
    if isinstance(value, list | tuple):
        return _one_weight(value[0]) if len(value) == 1 else None
    if isinstance(value, np.ndarray):
        if value.size != 1 or value.dtype.kind not in "iufO":
            return None
        return _one_weight(value.reshape(-1).tolist()[0])
    return None  # strings, bytes, None, complex, dicts, other objects


def _raises_naming(fn, names):
    """``fn()``, or a ValueError/TypeError whose message names one of ``names``; returns
    (result, None) or (None, error)."""
    try:
        return fn(), None
    except (ValueError, TypeError) as err:
        msg = str(err)
        assert any(n in msg for n in names), f"{type(err).__name__} names none of {names}: {msg}"
        return None, err


# -- share weights -----------------------------------------------------------------------------


def _old_allocation(w):
    total = w.sum(axis=-1, keepdims=True)
    return np.divide(w, total, out=np.full_like(w, 1.0 / w.shape[-1]), where=total > 0)


@FAST
@given(
    hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=1, max_dims=2, max_side=12),
        elements=st.floats(0.0, 1e300, allow_subnormal=True),
    )
)
def test_allocation_unchanged_wherever_the_plain_sum_is_finite(w):
    new = weights_to_allocation(w)
    with np.errstate(over="ignore"):
        finite = np.isfinite(w.sum(axis=-1))
    np.testing.assert_array_equal(new[finite], _old_allocation(w)[finite])
    np.testing.assert_allclose(new.sum(axis=-1), 1.0, rtol=1e-12)


@FAST
@given(
    n=st.integers(1, 12),
    top=st.floats(1e300, np.finfo(float).max),
    ratios=st.lists(st.floats(0.0, 1.0), min_size=12, max_size=12),
)
def test_allocation_of_weights_near_the_float_maximum_keeps_their_ratios(n, top, ratios):
    w = np.array([top, *(top * r for r in ratios[: n - 1])])
    a = weights_to_allocation(w)
    assert np.isfinite(a).all() and (a >= 0).all()
    np.testing.assert_allclose(a.sum(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(a * (w / top).sum(), w / top, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(weights_to_allocation(np.full(n, top)), 1.0 / n, rtol=1e-15)


def test_allocation_edge_weights():
    np.testing.assert_array_equal(weights_to_allocation([4.5e307] * 4), [0.25] * 4)
    np.testing.assert_allclose(weights_to_allocation([1e308, 1.0]), [1.0, 0.0], atol=1e-300)
    np.testing.assert_array_equal(weights_to_allocation([5e-324, 5e-324]), [0.5, 0.5])
    np.testing.assert_allclose(weights_to_allocation([1e-310, 3e-310]), [0.25, 0.75], rtol=1e-6)
    np.testing.assert_array_equal(weights_to_allocation([0.0, 0.0, 0.0]), [1 / 3] * 3)
    np.testing.assert_array_equal(
        weights_to_allocation([[1e308] * 3, [1, 1, 2]])[1], [0.25] * 2 + [0.5]
    )
    with pytest.raises(TypeError, match="real numbers"):
        weights_to_allocation(np.array(["1", "2"]))
    with pytest.raises(ValueError, match="shape"):
        weights_to_allocation(np.float64(1.0))


# -- actions -----------------------------------------------------------------------------------


@FAST
@given(n_uavs=st.integers(1, 4), data=st.data())
def test_parallel_env_step_either_flies_the_weights_or_names_the_agent(n_uavs, data):
    env = uav_fleet_v0.parallel_env(n_uavs=n_uavs)
    env.reset(seed=data.draw(st.integers(0, 2**32 - 1)))
    for _ in range(3):
        if not env.agents:
            break
        actions = {
            a: data.draw(st.one_of(ANY_VALUE, st.floats(0, 10), hnp.arrays(np.float32, 1)))
            for a in env.agents
        }
        weights = {a: _one_weight(v) for a, v in actions.items()}
        moves = env.num_moves
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no silent numpy conversion warnings either
            out, err = _raises_naming(lambda a=actions: env.step(a), list(env.agents))
        if all(w is not None for w in weights.values()):
            assert err is None, f"valid weights {weights} refused: {err}"
            obs, _, _, _, infos = out
            expected = weights_to_allocation(np.array([weights[a] for a in env.possible_agents]))
            shares = [infos[a]["share"] for a in env.possible_agents]
            np.testing.assert_array_equal(shares, expected)
            for a, o in obs.items():
                assert env.observation_space(a).contains(o)
                assert np.isfinite(infos[a]["health"]).all()
        else:
            assert err is not None, f"invalid actions {actions!r} accepted"
            named = [a for a in env.possible_agents if a in str(err)]
            assert any(weights[a] is None for a in named), (str(err), weights)
            assert env.num_moves == moves  # nothing flown


@FAST
@given(actions=st.one_of(ANY_VALUE.filter(lambda v: not isinstance(v, dict)), st.just(set())))
def test_parallel_env_step_needs_a_dict(actions):
    env = uav_fleet_v0.parallel_env(n_uavs=2)
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"takes a dict \{agent: action\}"):
        env.step(actions)


@FAST
@given(
    keys=st.lists(
        st.one_of(st.sampled_from(["uav_0", "uav_1", "uav_2"]), st.integers()), max_size=4
    )
)
def test_parallel_env_step_names_missing_and_unknown_agents(keys):
    env = uav_fleet_v0.parallel_env(n_uavs=2)
    env.reset(seed=0)
    actions = dict.fromkeys(keys, 1.0)
    if set(actions) == {"uav_0", "uav_1"}:
        env.step(actions)
        return
    with pytest.raises(ValueError, match=r"step\(\): (unknown agent|missing action)"):
        env.step(actions)


@FAST
@given(n_uavs=st.integers(1, 4), action=st.one_of(ANY_VALUE, hnp.arrays(np.float64, 4)))
def test_allocation_env_step_either_flies_the_weights_or_names_the_action(n_uavs, action):
    env = UAVFleetAllocationEnv(n_uavs=n_uavs)
    env.reset(seed=0)
    out, err = _raises_naming(lambda: env.step(action), ["action", "share weight"])
    try:
        w = np.asarray(action)
        valid = (
            w.dtype.kind in "iuf"
            and w.shape == (n_uavs,)
            and bool(np.isfinite(w).all() and (w >= 0).all())
        )
    except (ValueError, TypeError):
        valid = False
    if valid:
        assert err is None, err
        obs, _, _, _, info = out
        assert env.observation_space.contains(obs) and np.isfinite(info["health"]).all()
        np.testing.assert_array_equal(info["allocation"], weights_to_allocation(w.astype(float)))
    else:
        assert err is not None and env.num_moves == 0


# -- configuration -----------------------------------------------------------------------------


def _config_value(small):
    return st.one_of(small, ANY_VALUE.filter(lambda v: not _small_valid_int(v)))


def _small_valid_int(v) -> bool:
    """Integers in [1, 10**8) would build a real (possibly huge) fleet: drawn on purpose only."""
    try:
        return not isinstance(v, bool) and isinstance(v, numbers.Real) and 1 <= v < 10**8
    except TypeError:
        return False


def _field_dicts(cls):
    names = [f.name for f in fields(cls)]
    defaults = {f.name: f.default for f in fields(cls)}
    good = {
        name: st.just(defaults[name])
        | (st.floats(1.0, 2.0) if "severity" in name else st.nothing())
        for name in names
    }
    value = st.one_of(ANY_VALUE, st.sampled_from(list(defaults.values())))
    keys = st.one_of(st.sampled_from(names), st.text(max_size=4))
    return st.one_of(
        st.none(),
        st.dictionaries(keys, value, max_size=3),
        st.fixed_dictionaries({}, optional={n: good[n] | value for n in names}),
        ANY_VALUE,
    )


CONFIG = st.fixed_dictionaries(
    {},
    optional={
        "n_uavs": _config_value(st.integers(1, 6) | st.sampled_from([2.0, np.int64(3)])),
        "max_cycles": _config_value(st.integers(1, 5)),
        "max_distance": st.one_of(
            st.none(), st.floats(), st.floats(1e-3, MAX_DISTANCE), st.just(MAX_DISTANCE), ANY_VALUE
        ),
        "observe_fleet": st.one_of(st.booleans(), st.just(np.bool_(True)), ANY_VALUE),
        "n_hover_motors": _config_value(st.integers(1, 6)),
        "mission": _field_dicts(MissionParams),
        "degradation": _field_dicts(DegradationParams),
        "render_mode": st.one_of(st.none(), st.sampled_from(RENDER_MODES), ANY_VALUE),
        "n_uav": st.integers(1, 4),
    },
)


def _names_in(kwargs) -> list[str]:
    names = list(kwargs)
    for key in ("mission", "degradation"):
        if isinstance(kwargs.get(key), dict):
            names += [str(k) for k in kwargs[key]] + ["unknown field"]
    return names


@settings(FAST, max_examples=200)
@given(kwargs=CONFIG, seed=st.one_of(st.none(), st.integers(0, 2**64), ANY_VALUE))
def test_configuration_builds_a_valid_env_or_names_the_argument(kwargs, seed):
    for make in (uav_fleet_v0.parallel_env, UAVFleetAllocationEnv):
        if make is UAVFleetAllocationEnv:
            kwargs = {k: v for k, v in kwargs.items() if k not in ("observe_fleet", "n_uav")}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # gymnasium's render-mode notices
            env, err = _raises_naming(lambda: make(**kwargs), _names_in(kwargs))  # noqa: B023
        if err is not None:
            continue
        _, err = _raises_naming(lambda e=env: e.reset(seed=seed), ["seed"])
        integral = isinstance(seed, numbers.Integral) and not isinstance(seed, bool | np.bool_)
        assert (err is None) == (seed is None or (integral and seed >= 0)), (seed, err)
        if make is UAVFleetAllocationEnv:
            obs, _ = env.reset(seed=0)
            assert env.observation_space.contains(obs)
            obs, *_ = env.step(np.ones(env.n_uavs))
            assert env.observation_space.contains(obs)
        else:
            obs, _ = env.reset(seed=0)
            obs, *_, infos = env.step({a: 1.0 for a in env.agents})
            for a in env.possible_agents:
                assert env.observation_space(a).contains(obs[a])
                assert np.isfinite(infos[a]["health"]).all()


# -- long random episodes ----------------------------------------------------------------------


@st.composite
def episodes(draw, max_cycles=300):
    sev_hi = draw(st.floats(1.0, 2.0))
    sev = (draw(st.floats(1.0, sev_hi)), sev_hi)
    rate = 10 ** draw(st.floats(math.log10(MIN_WEAR_RATE) + 0.5, math.log10(MAX_WEAR_RATE) - 1))
    degradation = draw(
        st.sampled_from(
            [
                None,
                {"bearing_severity_range": sev, "coil_severity_range": sev},
                {"pre_onset_growth": draw(st.floats(1.0, 1.999)), "wear_scale": rate / 5},
                {"initial_health_scheme": "sparse", "coil_severity_range": (2.0, 2.0)},
            ]
        )
    )
    return {
        "n_uavs": draw(st.integers(1, 12)),
        "max_distance": draw(
            st.just(MAX_DISTANCE) | st.floats(1e-3, MAX_DISTANCE) | st.floats(10.0, 2000.0)
        ),
        "observe_fleet": draw(st.booleans()),
        "max_cycles": draw(st.integers(1, max_cycles)),
        "degradation": degradation,
    }


def _random_weights(rng, n):
    scale = 10.0 ** rng.uniform(-300, 307.5)
    w = rng.random(n) * scale
    w[rng.random(n) < 0.2] = 0.0
    return w


def _run_episode(kwargs, seed):
    env = uav_fleet_v0.parallel_env(**kwargs)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    steps, ended = 0, False
    while env.agents:
        w = _random_weights(rng, env.n_uavs)
        obs, rewards, terms, truncs, infos = env.step(dict(zip(env.agents, w, strict=True)))
        steps += 1
        shares = np.array([infos[a]["share"] for a in env.possible_agents])
        np.testing.assert_allclose(shares.sum(), 1.0, rtol=1e-9)
        for a in env.possible_agents:
            assert np.isfinite(infos[a]["health"]).all(), (kwargs, steps)
            assert env.observation_space(a).contains(obs[a]), (kwargs, steps)
            assert math.isfinite(rewards[a]) and rewards[a] >= 0
        assert env.state_space.contains(env.state())
        ended = all(terms.values()) or all(truncs.values())
        assert steps <= kwargs["max_cycles"]
    assert ended and (steps == kwargs["max_cycles"] or all(terms.values()))
    return steps


@settings(FAST, max_examples=25)
@given(kwargs=episodes(), seed=st.integers(0, 2**32 - 1))
def test_random_long_episodes_stay_finite_and_end(kwargs, seed):
    _run_episode(kwargs, seed)


@pytest.mark.slow
@settings(FAST, max_examples=2000)
@given(kwargs=episodes(max_cycles=1000), seed=st.integers(0, 2**32 - 1))
def test_random_long_episodes_stay_finite_and_end_many(kwargs, seed):
    _run_episode(kwargs, seed)
