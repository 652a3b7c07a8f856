"""Property (issue 37, item 4): a valid study config with one value made wrong — a wrong type, an out-of-range
number, an empty list — is refused by ``bdi-ppl run`` at plan time: one line naming the key and the value, exit 2,
nothing created. Only plan time runs (no pair): every example is one in-process ``bdi-ppl run … --set KEY=VALUE``.

The keys are every hyperparameter of the methods below (their kinds from the registry's defaults), every field of
the loop's config dataclass, and a handful of task and expert options; what counts as wrong is only the kind of
value (a string or a table for a number, a number for a choice, ...) and, for numbers, a negative value, NaN or
infinity, or above 1 for a probability: every such key of the package is a count, a scale, a rate or a probability.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bdi_ppl.loops.disturbance import DisturbanceLoopConfig
from bdi_ppl.loops.onpolicy import OnPolicyLoopConfig
from bdi_ppl.methods import get_method

CONFIGS = {
    "disturbance": ('name = "prop_d"\nloop = "disturbance"\ntask = "wall_wide"\nseeds = [0, 1]\n'
                    'methods = ["BC", "DART", "CVAE-BC", "UGP-BDI", "MHGP-BDI"]\n[loop_config]\nnum_iterations = 2\n'),
    "onpolicy": ('name = "prop_o"\nloop = "onpolicy"\ntask = "aperture"\nseeds = [0]\n'
                 'methods = ["BC", "DAgger", "EnsembleDAgger", "ThriftyDAgger", "DP-OnIL_UCB"]\n'
                 "[loop_config]\nnum_iterations = 2\n"),
}
METHODS = {"disturbance": ["BC", "DART", "CVAE-BC", "UGP-BDI", "MHGP-BDI"],
           "onpolicy": ["BC", "DAgger", "EnsembleDAgger", "ThriftyDAgger", "DP-OnIL_UCB"]}
LOOP_CONFIG = {"disturbance": DisturbanceLoopConfig, "onpolicy": OnPolicyLoopConfig}
#: the 2-D tasks' Layout fields and the waypoint expert's options mutated here, with their kinds
TASK_OPTIONS = {"max_steps": "int", "train_noise": "float", "test_noise": "float", "inertia_alpha": "float",
                "goal_radius": "float", "max_action": "float", "execution_noise_std": "float",
                "observe_velocity": "bool"}
EXPERT = {"noise_scale": "float", "fast_speed": "float", "slow_speed": "float", "lateral_gain": "float",
          "velocity_gain": "float", "route_choice": "str"}
#: probabilities (and the one rate) that must not exceed 1
AT_MOST_ONE = {"delta0", "chi_quantile", "novelty_quantile", "risk_quantile", "q_gamma", "inertia_alpha",
               "velocity_gain"}
def _kind(default: object) -> str:
    for kind, types in (("bool", bool), ("int", int), ("float", float), ("str", str), ("list", (list, tuple))):
        if isinstance(default, types):
            return kind
    return "optional"  # None by default (chi, max_points, precision_dims): a number or a list when set


def _targets(loop: str) -> list[tuple[str, str, str]]:
    """``(--set key path, leaf name, kind)`` for every key mutated in ``loop``'s config."""
    out = [(f"hyperparameters.{m}.{k}", k, _kind(v)) for m in METHODS[loop]
           for k, v in get_method(loop, m).defaults.items()]
    out += [(f"loop_config.{f.name}", f.name, _kind(f.default)) for f in dataclasses.fields(LOOP_CONFIG[loop])]
    out += [(f"task_options.{k}", k, kind) for k, kind in TASK_OPTIONS.items()]
    out += [(f"expert.{k}", k, kind) for k, kind in EXPERT.items()]
    return out + [("name", "name", "name"), ("loop", "loop", "str"), ("task", "task", "str"),
                  ("seeds", "seeds", "seeds"), ("methods", "methods", "methods")]


_words = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=8)
_negative = st.one_of(st.integers(max_value=-1), st.floats(max_value=-1e-6, allow_nan=False, allow_infinity=False))
_not_finite = st.sampled_from([math.nan, math.inf, -math.inf])
_table = st.just({})
_list = st.lists(st.integers(0, 3), min_size=1, max_size=2)


def _wrong(kind: str, leaf: str) -> st.SearchStrategy:
    """Values that are wrong for a key of ``kind``: another type, an out-of-range number, an empty list."""
    numbers_wrong_type = st.one_of(_words, st.booleans(), _list, _table, st.just([]))
    if kind == "int":
        return st.one_of(numbers_wrong_type, st.integers(max_value=-1), st.floats(0.1, 100).filter(
            lambda x: x != int(x)), _not_finite)
    if kind in ("float", "optional"):
        bad = [numbers_wrong_type if kind == "float" else st.one_of(_words, st.booleans(), _table, st.just([])),
               _negative, _not_finite]
        if leaf in AT_MOST_ONE:
            bad.append(st.floats(1.001, 1e6))
        return st.one_of(*bad)
    if kind == "bool":
        return st.one_of(_words, st.integers(0, 1), st.floats(0, 1), _list, _table, st.just([]))
    if kind == "str":  # a choice or a name: never a random word, which might be a valid one
        return st.one_of(st.integers(), st.booleans(), st.floats(allow_nan=False), _list, _table, st.just([]))
    if kind == "list":
        return st.one_of(_words, st.integers(), st.booleans(), _table, st.just([]),
                         st.lists(st.integers(max_value=0), min_size=1, max_size=2) if leaf == "hidden"
                         else st.just([]))
    if kind == "seeds":
        return st.one_of(st.just([]), st.lists(st.integers(max_value=-1), min_size=1, max_size=2),
                         st.lists(_words, min_size=1, max_size=2), st.integers(0, 3), _words, st.just([True]))
    if kind == "methods":
        return st.one_of(st.just([]), st.integers(), _table)
    assert kind == "name", kind
    return st.one_of(st.just(""), st.integers(), st.booleans(), _list, _table, st.just("a/b"))


def _toml(value: object) -> str:
    """``value`` as the TOML literal ``--set`` parses."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value + '"'  # letters and '_' / '/' only: no escapes needed
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    assert value == {}, value
    return "{}"


@st.composite
def _mutation(draw) -> tuple[str, str, str, object]:
    loop = draw(st.sampled_from(sorted(CONFIGS)))
    path, leaf, kind = draw(st.sampled_from(_targets(loop)))
    value = draw(_wrong(kind, leaf))
    return loop, path, leaf, value


class _Accepted(Exception):
    """The plan was accepted: the pairs would run now (they never do here)."""


def _never_run(*args, **kwargs):
    raise _Accepted


def _run(config: Path, out: Path, *sets: str) -> tuple[int | str, list[str]]:
    """In-process ``bdi-ppl run CONFIG --out OUT --set ...`` up to its pairs, which are not run: (exit status, or
    ``"accepted"`` if the plan was, and the stderr lines)."""
    from unittest import mock

    from bdi_ppl.cli import main

    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), mock.patch("bdi_ppl.study.execute_plans", _never_run):
            main(["run", str(config), "--out", str(out), "--workers", "1", *[a for s in sets for a in ("--set", s)]])
    except SystemExit as e:
        return e.code, err.getvalue().strip().splitlines()
    except _Accepted:
        return "accepted", err.getvalue().strip().splitlines()
    raise AssertionError("bdi-ppl run neither exited nor reached its pairs")


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(_mutation())
def test_one_wrong_value_is_refused_at_plan_time(mutation):
    loop, path, leaf, value = mutation
    with tempfile.TemporaryDirectory() as tmp:
        config, out = Path(tmp) / "c.toml", Path(tmp) / "run"
        config.write_text(CONFIGS[loop])
        code, lines = _run(config, out, f"{path}={_toml(value)}")
        assert code == 2 and len(lines) == 1 and lines[0].startswith("bdi-ppl: error: "), (path, value, lines)
        named = f"{leaf} = {value!r}" if "." in path else f"'{leaf}'"
        assert named in lines[0], (path, value, lines)
        assert not out.exists() and sorted(p.name for p in Path(tmp).iterdir()) == ["c.toml"]


@pytest.mark.parametrize("loop", sorted(CONFIGS))
def test_the_unmutated_configs_plan(loop, tmp_path):
    """The property's base configs are valid (else every mutation would be refused for another reason), and so is
    a right value set the same way."""
    (tmp_path / "c.toml").write_text(CONFIGS[loop])
    assert _run(tmp_path / "c.toml", tmp_path / "run")[0] == "accepted"
    assert _run(tmp_path / "c.toml", tmp_path / "run2", "loop_config.test_episodes=3", "expert.noise_scale=0.2",
                f"hyperparameters.{METHODS[loop][0]}.lr=0.005")[0] == "accepted"


@pytest.mark.parametrize("key, value", [("heteroscedastic", "yes"), ("tol", -1.0), ("max_iter", -1),
                                        ("max_points", "x"), ("beta", math.nan), ("num_components", True),
                                        ("warm_start", 1), ("episode_gate", 0), ("lengthscale_init", True)])
def test_mhgp_refuses_these(key, value):
    with pytest.raises(ValueError):
        get_method("disturbance", "MHGP-BDI").build({key: value})
