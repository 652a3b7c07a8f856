"""Study configs: TOML files in ``experiments/``, resolved (``[quick]`` merged in) and validated.

A config names a loop, a task, seeds, and methods; every key is checked, and an unknown key is an
error naming it. A ``methods`` entry is a registry name, or a table
``{label = "...", method = "...", hyperparameters = {...}}`` for a variant of one method.

A ``[sweep]`` table lists values and the resolver expands them into labelled runs (the cartesian product
over its keys, per method). A bare key is a hyperparameter (``sweep.chi = [1e-5, 1e-3]``: every listed
method that has ``chi`` runs once per value, labelled ``"DP-OnIL_UCB chi=1e-05"``; methods without it run
once, unlabelled); a dotted key names a value of ``task_options``, ``expert`` or ``loop_config``
(``sweep.expert.kappa = [0.0, 0.1]``), kept per run under ``run["overrides"]``. The expert option ``subject``
(``sweep.expert.subject = ["subject_a", ...]``) names a simulated demonstrator (:mod:`bdi_ppl.envs.subjects`) and
is checked here.

>>> cfg = resolve_config({"name": "t", "loop": "onpolicy", "task": "aperture", "seeds": [0],
...                       "methods": ["DAgger"]})
>>> cfg["runs"][0]["label"], cfg["loop_config"]
('DAgger', {})
>>> cfg = resolve_config({"name": "t", "loop": "onpolicy", "task": "aperture", "seeds": [0],
...                       "methods": ["BC", "DP-OnIL_UCB"], "sweep": {"chi": [1e-5, 1e-3]}})
>>> [r["label"] for r in cfg["runs"]]
['BC', 'DP-OnIL_UCB chi=1e-05', 'DP-OnIL_UCB chi=0.001']
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from bdi_ppl.methods import LOOPS, get_method

__all__ = ["load_config", "resolve_config", "parse_overrides", "run_sections", "SECTIONS"]

_TOP = {"name", "description", "loop", "task", "seeds", "methods", "loop_config", "task_options", "expert",
        "hyperparameters", "quick", "thesis", "sweep"}
SECTIONS = ("loop_config", "task_options", "expert")  # per-run sections a sweep may set


def loop_config_fields(loop: str) -> set[str]:
    """The keys a ``loop_config`` table may hold for ``loop`` (the loop config dataclass's fields)."""
    if loop == "disturbance":
        from bdi_ppl.loops.disturbance import DisturbanceLoopConfig as C
    else:
        from bdi_ppl.loops.onpolicy import OnPolicyLoopConfig as C
    return {f.name for f in dataclasses.fields(C)}


def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _fmt(value: Any) -> str:
    return str(value).lower() if isinstance(value, bool) else repr(value) if isinstance(value, float) else str(value)


def _sweep_axes(cfg: dict[str, Any]) -> dict[str, list[Any]]:
    """The ``[sweep]`` table as ``{key: values}`` (dotted keys for sections), validated."""
    raw = cfg.get("sweep", {})
    if not isinstance(raw, dict):
        raise ValueError(f"config key 'sweep' must be a table of lists; got {raw!r}")
    axes = _flatten(raw)
    for key, values in axes.items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"sweep.{key} must be a non-empty list of values; got {values!r}")
        head = key.split(".")[0]
        if "." in key and head not in SECTIONS:
            raise ValueError(f"sweep.{key}: a dotted sweep key must start with one of {SECTIONS}")
        if head == "loop_config" and key.split(".", 1)[1] not in loop_config_fields(cfg["loop"]):
            raise ValueError(f"sweep.{key}: {cfg['loop']} loop_config has no key {key.split('.', 1)[1]!r}; "
                             f"known: {sorted(loop_config_fields(cfg['loop']))}")
    return axes


def _expand(entry: dict[str, Any], spec_defaults: dict[str, Any], axes: dict[str, list[Any]]
            ) -> list[dict[str, Any]]:
    """One method entry × the sweep values that apply to it → labelled runs."""
    keys = [k for k in axes if "." in k or k in spec_defaults]
    runs = []
    for values in itertools.product(*(axes[k] for k in keys)):
        run = {"label": entry.get("label", entry["method"]), "method": entry["method"],
               "hyperparameters": dict(entry["hyperparameters"])}
        overrides: dict[str, dict[str, Any]] = {}
        for key, value in zip(keys, values, strict=True):
            if "." in key:
                section, name = key.split(".", 1)
                overrides.setdefault(section, {})[name] = value
            else:
                run["hyperparameters"][key] = value
            run["label"] += f" {key.split('.')[-1]}={_fmt(value)}"
        if overrides:
            run["overrides"] = overrides
        runs.append(run)
    return runs


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["loop_config.test_episodes=20", "seeds=[0, 1]"]`` → a nested dict; values are TOML literals
    (a bare word that is not valid TOML is taken as a string)."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"override {item!r} must look like KEY=VALUE (e.g. loop_config.test_episodes=20)")
        key, value = item.split("=", 1)
        try:
            parsed = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value
        node = out
        parts = key.strip().split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = parsed
    return out


def resolve_config(raw: dict[str, Any], *, quick: bool = False, overrides: dict[str, Any] | None = None
                   ) -> dict[str, Any]:
    """Validate ``raw`` and return the resolved config (with ``runs``: label, method, overrides).

    :param quick: merge the config's ``[quick]`` table in. :param overrides: a nested dict merged last
        (from :func:`parse_overrides`); its keys are validated like the file's.
    """
    if overrides:
        raw = _merge(raw, overrides)
        if quick and "quick" in raw:  # explicit overrides win over the [quick] table
            raw["quick"] = _merge(raw["quick"], overrides)
    unknown = set(raw) - _TOP
    if unknown:
        raise ValueError(f"config has unknown keys {sorted(unknown)}; allowed: {sorted(_TOP)}")
    for key in ("name", "loop", "task", "seeds", "methods"):
        if key not in raw:
            raise ValueError(f"config is missing the key {key!r}")
    if not isinstance(raw.get("quick", {}), dict):
        raise ValueError(f"config key 'quick' must be a table; got {raw['quick']!r}")
    cfg = _merge(raw, raw.get("quick", {})) if quick else copy.deepcopy(raw)
    cfg.pop("quick", None)
    cfg["quick"] = bool(quick)
    _check_shape(cfg)
    if cfg["loop"] not in LOOPS:
        raise ValueError(f"config key 'loop' must be one of {LOOPS}; got {cfg['loop']!r}")
    from bdi_ppl.envs.registry import TASKS

    if cfg["task"] not in TASKS:  # a registry row (bdi_ppl.envs.registry): 2-D, metaworld or UR5e
        raise ValueError(f"config key 'task' must be a registered task, one of {list(TASKS)}; got {cfg['task']!r}")
    seeds = cfg["seeds"]
    if not isinstance(seeds, list) or not seeds or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise ValueError(f"config key 'seeds' must be a non-empty list of non-negative ints; got {seeds!r}")
    hyper = cfg.get("hyperparameters", {})
    axes = _sweep_axes(cfg)
    runs = []
    for entry in cfg["methods"]:
        if isinstance(entry, str):
            entry = {"label": entry, "method": entry}
        if not isinstance(entry, dict) or "method" not in entry:
            raise ValueError(f"config 'methods' entries must be names or tables with 'method'; got {entry!r}")
        extra = set(entry) - {"label", "method", "hyperparameters"}
        if extra:
            raise ValueError(f"config 'methods' entry {entry!r} has unknown keys {sorted(extra)}")
        if not isinstance(entry["method"], str) or not isinstance(entry.get("label", ""), str) \
                or not isinstance(entry.get("hyperparameters", {}), dict):
            raise ValueError(f"config 'methods' entry {entry!r}: 'method' and 'label' must be strings and "
                             "'hyperparameters' a table")
        spec = get_method(cfg["loop"], entry["method"])
        overrides = {**hyper.get(entry["method"], {}), **entry.get("hyperparameters", {})}
        spec.resolve(overrides)  # raises on unknown hyperparameters
        runs += _expand({**entry, "hyperparameters": overrides}, spec.resolve(), axes)
    unused = [k for k in axes if "." not in k and not any(k in get_method(cfg["loop"], r["method"]).defaults
                                                          for r in runs)]
    if unused:
        raise ValueError(f"sweep keys {unused} are hyperparameters of none of the config's methods")
    labels = [r["label"] for r in runs]
    if len(set(labels)) != len(labels):
        raise ValueError(f"config 'methods' labels must be unique; got {labels}")
    unknown_h = set(hyper) - {r["method"] for r in runs}
    if unknown_h:
        raise ValueError(f"config 'hyperparameters' names methods not in 'methods': {sorted(unknown_h)}")
    cfg["runs"] = runs
    for key in SECTIONS:
        cfg.setdefault(key, {})
        if not isinstance(cfg[key], dict):
            raise ValueError(f"config key {key!r} must be a table")
    unknown_lc = set(cfg["loop_config"]) - loop_config_fields(cfg["loop"])
    if unknown_lc:
        raise ValueError(f"config 'loop_config' has unknown keys {sorted(unknown_lc)} for the {cfg['loop']} loop; "
                         f"known: {sorted(loop_config_fields(cfg['loop']))}")
    from bdi_ppl.envs.subjects import get_subject

    for run in runs:  # a simulated demonstrator (expert.subject) must exist before any work starts
        subject = run_sections(cfg, run)["expert"].get("subject")
        if subject is not None:
            try:
                get_subject(subject)
            except ValueError as e:
                raise ValueError(f"config 'expert.subject' of run {run['label']!r}: {e}") from None
    return cfg


def _check_shape(cfg: dict[str, Any]) -> None:
    """The kinds of a config's top-level values (a string, a list, a table), before anything reads them."""
    name = cfg["name"]
    if not isinstance(name, str) or not name.strip() or any(c in name for c in "/\\") or name in (".", ".."):
        raise ValueError(f"config key 'name' must be a non-empty string usable as a folder name; got {name!r}")
    for key in ("loop", "task"):
        if not isinstance(cfg[key], str):
            raise ValueError(f"config key {key!r} must be a string; got {cfg[key]!r}")
    if not isinstance(cfg.get("description", ""), str):
        raise ValueError(f"config key 'description' must be a string; got {cfg['description']!r}")
    if not isinstance(cfg["methods"], list) or not cfg["methods"]:
        raise ValueError(f"config key 'methods' must be a non-empty list of method names or tables; "
                         f"got {cfg['methods']!r}")
    for key in ("hyperparameters", "thesis", *SECTIONS):
        if not isinstance(cfg.get(key, {}), dict):
            raise ValueError(f"config key {key!r} must be a table; got {cfg[key]!r}")
    for method, table in cfg.get("hyperparameters", {}).items():
        if not isinstance(table, dict):
            raise ValueError(f"config key 'hyperparameters.{method}' must be a table of hyperparameters; "
                             f"got {table!r}")


def run_sections(cfg: dict[str, Any], run: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """``loop_config``, ``task_options`` and ``expert`` for one run: the config's, with the run's sweep
    values merged in."""
    over = run.get("overrides", {})
    return {key: {**cfg[key], **over.get(key, {})} for key in SECTIONS}


def load_config(path: str | Path, *, quick: bool = False, overrides: dict[str, Any] | None = None
                ) -> dict[str, Any]:
    """Read and resolve a TOML study config (see :func:`resolve_config`); ``path`` is a file or the name of a shipped
    study config (:func:`bdi_ppl.resources.config_path`)."""
    from bdi_ppl.resources import config_path

    path = config_path(path)
    if path.is_dir():
        raise ValueError(f"config {path} is a folder, not a TOML file")
    try:
        with path.open("rb") as f:
            raw = tomllib.load(f)
    except UnicodeDecodeError:
        raise ValueError(f"config {path} is not a TOML file (not UTF-8 text)") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"malformed TOML in config {path}: {e}") from None
    return resolve_config(raw, quick=quick, overrides=overrides)
