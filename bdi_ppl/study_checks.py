"""Plan-time checks of every value a study will use, by building what the config names.

:func:`bdi_ppl.config.resolve_config` checks a config's keys (an unknown key, task, method or seed); the values are
checked here, before a run folder is created or a worker started (:func:`bdi_ppl.study.plan_study`), by the very
code that would refuse them later, so a check cannot drift from what runs:

* each run's method is built once from its resolved hyperparameters (:meth:`MethodSpec.build`: the method's
  constructor builds its policy, precision estimator, Q-function, gate or MHGP unfitted, and their constructors
  check their arguments; nothing is fitted, no episode is run);
* each run's ``loop_config`` is turned into the loop's config dataclass (:class:`DisturbanceLoopConfig` /
  :class:`OnPolicyLoopConfig`), whose ``__post_init__`` checks types and ranges;
* each distinct ``task_options`` builds the task's env (then closes it), and each ``expert`` table builds the
  task's expert on it.

A refused value is one line naming where it is set, the method (or run) and the value:

    [hyperparameters.BC] lr = -1 (method 'BC'): lr must be a finite number > 0; got -1

When several keys of a table are set, the one named is the first that is refused on its own (with every other key
at its default); if only their combination is refused, all of them are named.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from bdi_ppl.config import run_sections
from bdi_ppl.methods import get_method

__all__ = ["ConfigValueError", "check_study_values"]

#: what a constructor raises for a bad argument (DESIGN.md); anything else is a bug and keeps its traceback
_REFUSALS = (ValueError, TypeError)


class ConfigValueError(ValueError):
    """A config value that the method, loop, task or expert it is meant for refuses."""


def _refusal(build: Callable[[dict[str, Any]], Any], values: dict[str, Any]) -> Exception | None:
    try:
        build(values)
    except _REFUSALS as e:
        return e
    return None


def _culprits(build: Callable[[dict[str, Any]], Any], given: Mapping[str, Any]) -> tuple[list[str], Exception] | None:
    """``None`` if ``build(given)`` succeeds; else the keys to blame and the error: the first key refused on its
    own, or all of them if only their combination is refused."""
    given = dict(given)
    error = _refusal(build, given)
    if error is None:
        return None
    for key, value in given.items():
        alone = _refusal(build, {key: value})
        if alone is not None:
            return [key], alone
    return list(given), error


def _one_line(error: Exception) -> str:
    text = " ".join(str(error).split())
    return text or type(error).__name__


def _hyper_source(cfg: dict[str, Any], run: dict[str, Any], key: str) -> str:
    """Where the config sets hyperparameter ``key`` of ``run``: a sweep axis, a methods entry, or the
    ``[hyperparameters.METHOD]`` table."""
    sweep = cfg.get("sweep", {})
    if key in sweep and not isinstance(sweep[key], dict):
        return f"sweep.{key}"
    for entry in cfg["methods"]:
        if not isinstance(entry, dict) or entry.get("method") != run["method"]:
            continue
        label = entry.get("label", entry["method"])
        if key in entry.get("hyperparameters", {}) and (run["label"] == label or run["label"].startswith(label + " ")):
            return f"methods entry {label!r}: hyperparameters.{key}"
    return f"[hyperparameters.{run['method']}] {key}"


def _section_source(section: str, run: dict[str, Any], key: str) -> str:
    if key in run.get("overrides", {}).get(section, {}):
        return f"sweep.{section}.{key}"
    return f"[{section}] {key}"


def _where(sources: list[str], values: Mapping[str, Any], keys: list[str]) -> str:
    return ", ".join(f"{s} = {values[k]!r}" for s, k in zip(sources, keys, strict=True))


def _key(*parts: Any) -> str:
    return json.dumps(parts, sort_keys=True, default=repr)


def _check_methods(cfg: dict[str, Any]) -> None:
    seen: set[str] = set()
    for run in cfg["runs"]:
        spec = get_method(cfg["loop"], run["method"])
        given = run["hyperparameters"]
        if _key(run["method"], given) in seen:
            continue
        seen.add(_key(run["method"], given))
        found = _culprits(spec.build, given)
        if found is None:
            continue
        keys, error = found
        if not keys:
            raise ConfigValueError(f"method {run['method']!r}: its registry defaults are refused: {_one_line(error)}")
        where = _where([_hyper_source(cfg, run, k) for k in keys], given, keys)
        who = f"method {run['method']!r}" + (f", run {run['label']!r}" if run["label"] != run["method"] else "")
        raise ConfigValueError(f"{where} ({who}): {_one_line(error)}")


def _loop_config_class(loop: str) -> type:
    if loop == "disturbance":
        from bdi_ppl.loops.disturbance import DisturbanceLoopConfig

        return DisturbanceLoopConfig
    from bdi_ppl.loops.onpolicy import OnPolicyLoopConfig

    return OnPolicyLoopConfig


def _check_sections(cfg: dict[str, Any], section: str, build: Callable[[dict[str, Any], dict], Any]) -> None:
    """``build(values, sections)`` for each run's distinct ``section`` table (``sections``: the run's other
    tables); a refusal names the key, its run if a sweep set it, and the value."""
    seen: set[str] = set()
    for run in cfg["runs"]:
        sections = run_sections(cfg, run)
        given = sections[section]
        # the expert is built on the run's env: the same expert table on another env is checked again
        seen_as = _key(given, sections["task_options"] if section == "expert" else None)
        if seen_as in seen:
            continue
        seen.add(seen_as)
        found = _culprits(lambda values, _s=sections: build(values, _s), given)
        if found is None:
            continue
        keys, error = found
        if not keys:  # the task's (or its expert's) own defaults: not a user error
            raise RuntimeError(f"the {section} defaults of task {cfg['task']!r} are refused: {_one_line(error)}")
        sources = [_section_source(section, run, k) for k in keys]
        swept = any(s.startswith("sweep.") for s in sources)
        where = _where(sources, given, keys) + (f" (run {run['label']!r})" if swept else "")
        raise ConfigValueError(f"{where}: {_one_line(error)}")


#: (task, task options, expert options) this process has built without a refusal: building an env is deterministic,
#: and a metaworld env takes ≈ 0.3 s, so a suite or a sweep over other tables builds each once
_BUILT: set[str] = set()


def _build_env(cfg: dict[str, Any], options: dict[str, Any]) -> None:
    from bdi_ppl.envs import make_task

    key = _key(cfg["task"], options)
    if key not in _BUILT:
        make_task(cfg["task"], **options).close()
        _BUILT.add(key)


def _build_expert(cfg: dict[str, Any], options: dict[str, Any], sections: dict[str, Any]) -> None:
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert

    key = _key(cfg["task"], sections["task_options"], options)
    if key in _BUILT:
        return
    env = make_task(cfg["task"], **sections["task_options"])
    try:
        make_expert(env, np.random.default_rng(0), **options)
    finally:
        env.close()
    _BUILT.add(key)


def check_study_values(cfg: dict[str, Any]) -> None:
    """Check every value of the resolved config ``cfg`` (:func:`bdi_ppl.config.load_config`) by building each
    run's loop config, method, task env and expert once (see the module docstring); nothing is fitted or run.

    :raises ConfigValueError: (a ``ValueError``) one line naming the key, the method or run, and the value.
    """
    loop_config = _loop_config_class(cfg["loop"])
    _check_sections(cfg, "loop_config", lambda values, _s: loop_config(**values))
    _check_methods(cfg)
    _check_sections(cfg, "task_options", lambda values, _s: _build_env(cfg, values))
    _check_sections(cfg, "expert", lambda values, s: _build_expert(cfg, values, s))
