"""Property-based tests over uav_fleet_v1's public inputs (issue 25), as ``test_env_properties``
does for v0: whatever a user passes to ``uav_fleet_v1.parallel_env`` or to ``step``, the only
allowed outcomes are a working env or a valid step (every reward term finite, observations and
state inside their spaces) or a ``ValueError``/``TypeError`` whose message names a field or an
agent at fault; a value outside what the spec allows is never accepted, one inside it never
refused.
"""

from __future__ import annotations

import math
import numbers
import warnings
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from test_env_properties import ANY_VALUE, FAST, _raises_naming

from uav_fleet_env import uav_fleet_v1
from uav_fleet_env.allocation import ACTION_ENCODINGS
from uav_fleet_env.checks import RENDER_MODES
from uav_fleet_env.core.demand import MAX_FORECAST, DemandParams
from uav_fleet_env.core.maintenance import MAX_COST, MAX_MISSIONS, SCENARIOS
from uav_fleet_env.core.memory import MAX_FLEET_BYTES
from uav_fleet_env.core.params import MAX_DISTANCE
from uav_fleet_env.parallel_env import AGENT_DEATH_MODES

# -- numbers of every type ---------------------------------------------------------------------

HUGE_INTS = st.tuples(st.sampled_from([1, -1]), st.sampled_from([63, 64, 1024, 3000])).map(
    lambda p: p[0] * 2 ** p[1]
)
"""Ints at int64's end and beyond float64 (and as a Python int, printable: below 4300 digits)."""
NUMPY_SCALARS = st.one_of(
    st.builds(np.float64, st.floats()),
    st.builds(np.float32, st.floats(width=32)),
    st.builds(np.float16, st.floats(width=16)),
    st.builds(np.int64, st.integers(-(2**63), 2**63 - 1)),
    st.builds(np.int8, st.integers(-128, 127)),
    st.builds(np.uint64, st.integers(0, 2**64 - 1)),
    st.builds(np.bool_, st.booleans()),
)
_NUMBERS = st.one_of(
    st.floats(),  # NaN, inf, -inf, negative, subnormal, huge
    st.floats(0.0, 1e308),
    st.integers(-(2**70), 2**70),
    HUGE_INTS,
    NUMPY_SCALARS,
    st.fractions(),
    HUGE_INTS.map(Fraction),
    st.booleans(),
)
ANYTHING = st.one_of(_NUMBERS, ANY_VALUE).filter(lambda v: not _small_valid_int(v))
"""Anything a user might pass for a number: of every type, NaN, inf, negative, huge."""


def _small_valid_int(v) -> bool:
    """Integers in [7, 10**8) would build a real (possibly huge) fleet: drawn on purpose only."""
    x = _real(v)
    return x is not None and 7 <= x < 10**8


def _valid_int(low, high, *edges):
    """An integer in [low, high] as every type that means it, or one of ``edges``."""
    n = st.integers(low, high)
    edge = st.sampled_from(edges) if edges else st.nothing()
    return st.one_of(n, n.map(float), n.map(np.int64), n.map(np.uint8), n.map(Fraction), edge)


def _valid_real(low, high, *edges):
    x = st.floats(low, high)
    return st.one_of(x, x.map(np.float64), x.map(np.float32), st.sampled_from(edges))


DEMAND_FIELDS = frozenset(DemandParams.__dataclass_fields__)
VALID_DEMANDS = (
    {"forecast": 0},
    {"forecast": 3, "forecast_noise": 0.5},
    {"forecast": 12, "mean_lull": 1, "mean_surge": 1.0},
    {"lull_distance": (0, 10), "surge_distance": (20.0, 40.0), "fleet_range": 40.0},
    {"surge_distance": (500.0, 700.0), "fleet_range": np.float32(700)},  # beyond max_distance 200
    {},
)
"""Dicts of ``DemandParams`` fields the spec allows (on their own: with ``max_cycles`` and
``max_distance`` they may not fit)."""
BAD_DEMANDS = (
    {"forecast": -1},
    {"forecast": 2.5},
    {"forecast": MAX_FORECAST + 1},
    {"forecast": True},
    {"nope": 1},
    {"lull_distance": (70.0, 30.0)},
    {"lull_distance": (-1.0, 30.0)},
    {"surge_distance": (50.0, 60.0)},
    {"surge_distance": (190.0, math.inf)},
    {"mean_lull": 0.5},
    {"mean_surge": math.nan},
    {"forecast_noise": -0.1},
    {"forecast_noise": math.inf},
    {"fleet_range": 0.0},
    "prescriptive",
)
"""Demands the spec refuses on their own."""


VALID = {
    "n_uavs": _valid_int(1, 6),
    "n_hover_motors": _valid_int(1, 4),
    "max_cycles": _valid_int(1, 12, MAX_MISSIONS, 1e12),
    "repair_time": _valid_int(2, 12, None, MAX_MISSIONS),
    "maintenance_time": _valid_int(1, 3, None, MAX_MISSIONS - 1),
    "repair_cost": _valid_real(0.0, MAX_COST, MAX_COST, 0, np.float32(1e12)),
    "maintenance_cost": _valid_real(0.0, MAX_COST, MAX_COST, 10**12, np.float16(0)),
    "hangar_slots": _valid_int(1, 8, None, 2**3000),
    "uav_range": _valid_real(1e-3, 1e3, math.inf, np.float16("inf"), 1e308, 2**1000),
    "max_distance": _valid_real(1e-3, MAX_DISTANCE, None, MAX_DISTANCE, 10**6),
    "scenario": st.sampled_from(sorted(SCENARIOS)),
    "demand": st.sampled_from([None, DemandParams(forecast=2), *VALID_DEMANDS]),
    "observe_fleet": st.sampled_from([False, True, np.bool_(True)]),
    "agent_death": st.sampled_from(AGENT_DEATH_MODES),
    "action_encoding": st.sampled_from(ACTION_ENCODINGS),
    "render_mode": st.sampled_from([None, *RENDER_MODES]),
}
"""What the spec allows for each argument, edges included."""
EDGES = {
    "n_uavs": st.sampled_from([0, -1, 2.5, 10**8, 2**63, np.float32("nan")]),
    "max_cycles": st.sampled_from([0, MAX_MISSIONS + 1, 2**63, 1e13, math.inf]),
    "repair_time": st.sampled_from([0, MAX_MISSIONS + 1, 2**63, 2**64, 1.5]),
    "maintenance_time": st.sampled_from([0, MAX_MISSIONS + 1, 2**63]),
    "repair_cost": st.sampled_from([np.nextafter(MAX_COST, math.inf), 1e308, -0.5, 10**13]),
    "maintenance_cost": st.sampled_from([np.nextafter(MAX_COST, math.inf), 1e308, math.inf]),
    "uav_range": st.sampled_from([0, -math.inf, -1e-300, math.nan]),
    "max_distance": st.sampled_from([0.0, 2 * MAX_DISTANCE, math.inf]),
    "demand": st.sampled_from(BAD_DEMANDS),
}
"""Values just beyond what the spec allows."""
BAD = {name: st.one_of(EDGES.get(name, st.nothing()), ANYTHING) for name in VALID}
# (None and {} are demands the spec allows: drawn as valid ones only)
BAD["demand"] = st.one_of(
    EDGES["demand"],
    ANYTHING.filter(lambda v: v is not None and not (isinstance(v, dict) and not v)),
)


@st.composite
def _one_bad(draw):
    kwargs = draw(st.fixed_dictionaries({}, optional=VALID))
    name = draw(st.sampled_from([*VALID, "n_uav"]))
    kwargs[name] = draw(BAD.get(name, st.integers(1, 4)))  # n_uav: a typo of n_uavs
    return kwargs


CONFIG = st.one_of(
    st.fixed_dictionaries({}, optional=VALID),
    _one_bad(),
    st.fixed_dictionaries({}, optional={k: st.one_of(v, BAD[k]) for k, v in VALID.items()}),
)
"""Valid arguments, valid ones but one (of any value), and anything for any of them."""
LONG_REPR = pytest.mark.filterwarnings("ignore:Generating overly large repr")  # (of CONFIG)
MISSION_FIELDS = ("max_cycles", "repair_time", "maintenance_time")
COST_FIELDS = ("repair_cost", "maintenance_cost")


# -- what the spec allows ----------------------------------------------------------------------


def _real(v) -> float | None:
    """``v`` as a float if it is a real number within float64 (a bool is not), else None."""
    if not isinstance(v, numbers.Real) or isinstance(v, bool | np.bool_):
        return None
    try:
        return float(v)
    except OverflowError:
        return None


def _integer(v, maximum: float = math.inf) -> int | None:
    """``v`` as an int if it is an integer in ``[1, maximum]`` (4.0 counts), else None."""
    if not (isinstance(v, numbers.Integral) and not isinstance(v, bool | np.bool_)):
        x = _real(v)  # a float or a Fraction: within float64, and integral
        if x is None or not (math.isfinite(x) and x.is_integer()):
            return None
    n = int(v)
    return n if 1 <= n <= maximum else None


def _expected(name: str, v):
    """What the env stores for field ``name`` given ``v``, or ``_BAD`` where it must refuse it."""
    optional = name in ("repair_time", "maintenance_time", "hangar_slots")
    if v is None and (optional or name == "max_distance"):
        return None
    if name in ("n_uavs", "n_hover_motors"):
        n = _integer(v, 10**8 - 1)  # beyond: the memory guard (named) refuses it
        return _BAD if n is None else n
    if name in (*MISSION_FIELDS, "hangar_slots"):
        n = _integer(v, MAX_MISSIONS if name != "hangar_slots" else math.inf)
        return _BAD if n is None else n
    x = _real(v)
    if x is None or math.isnan(x):
        return _BAD
    if name in COST_FIELDS:
        return x if 0 <= x <= MAX_COST else _BAD
    if name == "uav_range":
        return x if x > 0 else _BAD  # inf: no cap
    assert name == "max_distance"
    return x if 0 < x <= MAX_DISTANCE else _BAD


_BAD = object()
_CHOICES = {
    "scenario": tuple(SCENARIOS),
    "agent_death": AGENT_DEATH_MODES,
    "action_encoding": ACTION_ENCODINGS,
    "render_mode": (None, *RENDER_MODES),
}


def _expected_demand(v):
    """The ``DemandParams`` the env stores for ``demand=v`` (None: none), or ``_BAD``."""
    if v is None or isinstance(v, DemandParams):
        return v
    if isinstance(v, dict) and any(_same_dict(v, d) for d in VALID_DEMANDS):
        return DemandParams(**v)
    return _BAD


def _same_dict(a: dict, b: dict) -> bool:
    # (ANYTHING's dicts hold arrays: their values are compared only under the same keys)
    return a.keys() == b.keys() and all(a[k] is b[k] or a[k] == b[k] for k in a)


def _demand_names(v) -> list[str]:
    """What an error about ``demand=v`` may name: the argument, or a field of the dict."""
    return ["demand", *(k for k in v if k in DEMAND_FIELDS)] if isinstance(v, dict) else ["demand"]


def _refused_fields(kwargs) -> list[str]:
    """The arguments the spec refuses on their own (an error must name one of them)."""
    bad = []
    for name, v in kwargs.items():
        if name == "demand":
            if _expected_demand(v) is _BAD:
                bad += _demand_names(v)
            continue
        if name in _CHOICES:
            ok = (v is None or isinstance(v, str)) and v in _CHOICES[name]
        elif name == "observe_fleet":
            ok = isinstance(v, bool | np.bool_)
        elif name == "n_uav":
            ok = False
        else:
            ok = _expected(name, v) is not _BAD
        if not ok:
            bad.append(name)
    return bad


def _config_test(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no silent overflow or conversion warning either
        names = [*kwargs, *_demand_names(kwargs.get("demand"))]
        env, err = _raises_naming(lambda: uav_fleet_v1.parallel_env(**kwargs), names)
    bad = _refused_fields(kwargs)
    name = kwargs.get("scenario", "maintenance")
    scenario = SCENARIOS.get(name) if isinstance(name, str) else None  # (None: refused)
    value = {
        name: _expected(name, kwargs[name]) if name in kwargs else getattr(scenario, name, None)
        for name in (*MISSION_FIELDS, *COST_FIELDS, "hangar_slots", "uav_range")
    }
    m, r = value["maintenance_time"], value["repair_time"]
    if isinstance(m, int) and isinstance(r, int) and m >= r:  # the rules across fields
        bad += ["must be < repair_time"]
    if "demand" in kwargs:
        demand = _expected_demand(kwargs["demand"])
    else:  # (the scenario's; a refused scenario has none)
        demand = getattr(scenario, "demand", None)
    if isinstance(demand, DemandParams):
        cycles = value["max_cycles"]
        if isinstance(cycles, int) and demand.forecast > cycles:  # a forecast within the episode
            bad += ["max_cycles"]
        elif isinstance(cycles, int) and demand.episode_bytes(cycles) > MAX_FLEET_BYTES:
            bad += ["max_cycles"]  # an episode's demand is drawn whole: within the memory guard
        md = _expected("max_distance", kwargs.get("max_distance"))
        if md is not _BAD and demand.max_distance > (200.0 if md is None else md):
            bad += ["max_distance"]  # the surges within the observations' distance scale
    event("refused" if bad else "valid")
    if bad:
        assert err is not None, f"{bad} accepted: {kwargs!r:.300}"
        assert any(name in str(err) for name in bad), (bad, str(err))
        return
    assert err is None, f"valid arguments refused: {err}"
    for name, v in value.items():
        stored = getattr(env.params, name)
        assert stored == v and type(stored) is type(v), (name, stored, v)
    assert env.params.demand == demand
    if demand is not None and value["max_cycles"] > 10**6:
        return  # (its demand, drawn whole at reset, takes seconds: the env is built all right)
    _fly_a_few_missions(env)


def _fly_a_few_missions(env):
    obs, _ = env.reset(seed=0)
    for a in env.agents:
        assert env.observation_space(a).contains(obs[a])
    assert env.state_space.contains(env.state())
    if env.max_cycles > 50:  # (with everyone down, one step flies missions until one is back)
        return
    for t in range(3):
        if not env.agents:
            break
        with np.errstate(over="raise", divide="raise", invalid="raise"):  # (underflow is fine)
            out = env.step({a: [1.0, float(t == 0 and a == env.agents[0])] for a in env.agents})
        _check_step(env, out)


def _check_step(env, out):
    obs, rewards, terms, truncs, infos = out
    assert obs.keys() == rewards.keys() == terms.keys() == truncs.keys() == infos.keys()
    for a, info in infos.items():
        terms_ = info["mission_reward"], info["repair_costs"], info["maintenance_costs"]
        assert all(math.isfinite(x) for x in (*terms_, rewards[a])), (a, terms_, rewards[a])
        if info["missions_skipped"] == 0:  # (skipped missions fly nobody and cost nothing)
            assert rewards[a] == terms_[0] - terms_[1] - terms_[2]
        assert env.observation_space(a).contains(obs[a]), a
        assert np.isfinite(info["health"]).all()
    assert env.state_space.contains(env.state())
    shares = np.array([infos[a]["share"] for a in infos])
    flew = np.array([infos[a]["flew"] for a in infos])
    assert np.isfinite(shares).all() and (shares >= 0).all() and (shares[~flew] == 0).all()
    if len(infos) == env.n_uavs and flew.any():
        np.testing.assert_allclose(shares.sum(), 1.0, rtol=1e-9)


@LONG_REPR
@settings(FAST, max_examples=150)
@given(kwargs=CONFIG)
def test_configuration_builds_a_valid_env_or_names_the_field(kwargs):
    _config_test(kwargs)


@pytest.mark.slow
@LONG_REPR
@settings(FAST, max_examples=3000)
@given(kwargs=CONFIG)
def test_configuration_builds_a_valid_env_or_names_the_field_many(kwargs):
    _config_test(kwargs)


# -- actions -----------------------------------------------------------------------------------


def _holds_bool(value) -> bool:
    if isinstance(value, list | tuple):
        return any(_holds_bool(x) for x in value)
    return isinstance(value, bool | np.bool_) or (
        isinstance(value, np.ndarray) and value.dtype == np.bool_
    )


def _pair(value, encoding: str) -> tuple[float, bool] | None:
    """The (share action, request) ``value`` stands for, or None where the spec refuses it: two
    real numbers (not bools) in any shape of size 2, the share finite (a weight also >= 0), the
    request not NaN."""
    try:
        v = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if v.dtype.kind == "O":  # (how numpy holds an int beyond 64 bits, a Fraction, ...)
        xs = [_real(x) for x in v.reshape(-1).tolist()]
        if None in xs:
            return None
        v = np.array(xs)
    elif v.dtype.kind not in "iuf" or (isinstance(value, list | tuple) and _holds_bool(value)):
        return None
    if v.size != 2:
        return None
    w, m = (float(x) for x in v.reshape(-1).tolist())
    if not math.isfinite(w) or (encoding == "weight" and w < 0) or math.isnan(m):
        return None
    return w, m > 0.5


_FINITE = st.floats(allow_nan=False, allow_infinity=False)
VALID_ACTIONS = st.one_of(
    st.tuples(st.floats(0.0, 10.0), st.sampled_from([0.0, 1.0, 0.5, 0.51])).map(list),
    st.tuples(st.floats(0.0, 1e308), st.floats(allow_nan=False)),
    hnp.arrays(np.float32, 2, elements=st.floats(0.0, 1.0, width=32)),
)
"""Actions the spec accepts with either encoding."""
ACTIONS = st.one_of(
    VALID_ACTIONS,
    st.tuples(st.floats(0.0, 1.0), st.sampled_from([True, np.False_])).map(list),  # numpy: floats
    hnp.arrays(
        st.sampled_from([np.float64, np.float32, np.float16, np.int64, np.uint8]),
        st.sampled_from([(2,), (1, 2), (2, 1), (1,), (3,), ()]),
    ),
    st.tuples(st.one_of(_NUMBERS, _FINITE), st.one_of(_NUMBERS, _FINITE)),
    st.lists(st.one_of(_NUMBERS, _FINITE), max_size=3),
    ANY_VALUE,
)
"""Actions of one agent: mostly valid, and NaN, inf, negative, huge, of every type and shape."""
UNKNOWN_AGENTS = st.sampled_from(["uav_9", "uav_-1", "UAV_0", "agent_0", 3, None])


@st.composite
def v1_envs(draw):
    scenario = draw(st.sampled_from(sorted(SCENARIOS)))
    repair = draw(st.sampled_from([None, 2, 4])) if scenario == "attrition" else 4
    max_cycles = draw(st.integers(1, 12))
    # (a scenario's demand, forecast within the short horizon, exact or not; or none)
    forecast = {"forecast": draw(st.integers(0, max_cycles))}
    noise = draw(st.sampled_from([{}, {"forecast_noise": 0.3}, {"forecast_noise": 5.0}]))
    demand = None if SCENARIOS[scenario].demand is None else {**forecast, **noise}
    return {
        "n_uavs": draw(st.integers(1, 4)),
        "scenario": scenario,
        "demand": demand,
        "max_cycles": max_cycles,
        "repair_time": repair,
        "maintenance_time": draw(st.sampled_from([None, 1, repair - 1])) if repair else None,
        "repair_cost": draw(st.sampled_from([0.0, 400.0, MAX_COST])),
        "maintenance_cost": draw(st.sampled_from([0.0, 300.0, MAX_COST])),
        "hangar_slots": draw(st.sampled_from([None, 1, 2])),
        "uav_range": draw(st.sampled_from([math.inf, 40.0, 80.0])),
        "max_distance": draw(st.sampled_from([200.0, 800.0, MAX_DISTANCE])),
        "observe_fleet": draw(st.booleans()),
        "agent_death": draw(st.sampled_from(AGENT_DEATH_MODES)),
        "action_encoding": draw(st.sampled_from(ACTION_ENCODINGS)),
    }


def _actions_test(config, data):
    env = uav_fleet_v1.parallel_env(**config)
    env.reset(seed=data.draw(st.integers(0, 2**32 - 1), label="seed"))
    encoding = config["action_encoding"]
    for _ in range(3 * config["max_cycles"]):
        if not env.agents:
            break
        live = list(env.agents)
        keys = list(live)
        if data.draw(st.integers(0, 5), label="keys wrong") == 0:
            down = [a for a in env.possible_agents if a not in live]
            extra = data.draw(st.lists(st.one_of(UNKNOWN_AGENTS, *map(st.just, down)), max_size=2))
            drop = data.draw(st.sets(st.sampled_from(live), max_size=len(live)))
            keys = [a for a in keys if a not in drop] + extra
        # valid actions, or all valid but one (of any value), or any action for any agent
        mode = data.draw(st.sampled_from(["valid", "one", "any"]), label="actions")
        odd = data.draw(st.sampled_from(keys)) if mode == "one" and keys else None
        actions = {
            k: data.draw(ACTIONS if mode == "any" or k == odd else VALID_ACTIONS, label=str(k))
            for k in keys
        }
        pairs = {k: _pair(v, encoding) for k, v in actions.items()}
        elapsed, health = int(env.sim.missions_elapsed[0]), env.sim.health.copy()
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no silent numpy conversion warnings either
            names = [*map(str, actions), *live]
            out, err = _raises_naming(lambda a=actions: env.step(a), names)
        wrong_keys = set(actions) != set(live)
        valid = not wrong_keys and all(p is not None for p in pairs.values())
        event("valid step" if valid else "refused: agents" if wrong_keys else "refused: action")
        if valid:
            assert err is None, f"valid actions {actions!r:.300} refused: {err}"
            _check_step(env, out)
            for a in live:
                assert out[4][a]["maintenance_requested"] == pairs[a][1]
            continue
        assert err is not None, f"invalid actions {actions!r:.300} accepted"
        at_fault = (
            {str(k) for k in set(actions) ^ set(live)}
            if wrong_keys
            else {a for a, p in pairs.items() if p is None}
        )
        assert any(a in str(err) for a in at_fault), (str(err), at_fault)
        assert env.agents == live and int(env.sim.missions_elapsed[0]) == elapsed  # nothing flown
        np.testing.assert_array_equal(env.sim.health, health)


@settings(FAST, max_examples=60)
@given(config=v1_envs(), data=st.data())
def test_step_either_flies_the_actions_or_names_the_agent(config, data):
    _actions_test(config, data)


@pytest.mark.slow
@settings(FAST, max_examples=1000)
@given(config=v1_envs(), data=st.data())
def test_step_either_flies_the_actions_or_names_the_agent_many(config, data):
    _actions_test(config, data)
