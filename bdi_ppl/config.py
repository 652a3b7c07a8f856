"""Study configs: TOML files in ``experiments/``, resolved (``[quick]`` merged in) and validated.

A config names a loop, a task, seeds, and methods; every key is checked, and an unknown key is an
error naming it. A ``methods`` entry is a registry name, or a table
``{label = "...", method = "...", hyperparameters = {...}}`` for variants of one method (the χ sweep).

>>> cfg = resolve_config({"name": "t", "loop": "onpolicy", "task": "aperture", "seeds": [0],
...                       "methods": ["DAgger"]})
>>> cfg["runs"][0]["label"], cfg["loop_config"]
('DAgger', {})
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from bdi_ppl.methods import LOOPS, get_method

__all__ = ["load_config", "resolve_config", "parse_overrides"]

_TOP = {"name", "description", "loop", "task", "seeds", "methods", "loop_config", "task_options", "expert",
        "hyperparameters", "quick", "thesis"}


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
    cfg = _merge(raw, raw.get("quick", {})) if quick else copy.deepcopy(raw)
    cfg.pop("quick", None)
    cfg["quick"] = bool(quick)
    if cfg["loop"] not in LOOPS:
        raise ValueError(f"config key 'loop' must be one of {LOOPS}; got {cfg['loop']!r}")
    seeds = cfg["seeds"]
    if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) and s >= 0 for s in seeds):
        raise ValueError(f"config key 'seeds' must be a non-empty list of non-negative ints; got {seeds!r}")
    hyper = cfg.get("hyperparameters", {})
    runs = []
    for entry in cfg["methods"]:
        if isinstance(entry, str):
            entry = {"label": entry, "method": entry}
        if not isinstance(entry, dict) or "method" not in entry:
            raise ValueError(f"config 'methods' entries must be names or tables with 'method'; got {entry!r}")
        extra = set(entry) - {"label", "method", "hyperparameters"}
        if extra:
            raise ValueError(f"config 'methods' entry {entry!r} has unknown keys {sorted(extra)}")
        spec = get_method(cfg["loop"], entry["method"])
        overrides = {**hyper.get(entry["method"], {}), **entry.get("hyperparameters", {})}
        spec.resolve(overrides)  # raises on unknown hyperparameters
        runs.append({"label": entry.get("label", entry["method"]), "method": entry["method"],
                     "hyperparameters": overrides})
    labels = [r["label"] for r in runs]
    if len(set(labels)) != len(labels):
        raise ValueError(f"config 'methods' labels must be unique; got {labels}")
    unknown_h = set(hyper) - {r["method"] for r in runs}
    if unknown_h:
        raise ValueError(f"config 'hyperparameters' names methods not in 'methods': {sorted(unknown_h)}")
    cfg["runs"] = runs
    for key in ("loop_config", "task_options", "expert"):
        cfg.setdefault(key, {})
        if not isinstance(cfg[key], dict):
            raise ValueError(f"config key {key!r} must be a table")
    return cfg


def load_config(path: str | Path, *, quick: bool = False, overrides: dict[str, Any] | None = None
                ) -> dict[str, Any]:
    """Read and resolve a TOML study config (see :func:`resolve_config`)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"config {path} does not exist")
    with path.open("rb") as f:
        raw = tomllib.load(f)
    return resolve_config(raw, quick=quick, overrides=overrides)
