"""Study configs: every shipped config resolves (full and quick); bad keys are named."""

from __future__ import annotations

from pathlib import Path

import pytest

from bdi_ppl.config import load_config, resolve_config
from bdi_ppl.loops.disturbance import DisturbanceLoopConfig
from bdi_ppl.loops.onpolicy import OnPolicyLoopConfig

CONFIGS = sorted((Path(__file__).parent.parent / "experiments").glob("*.toml"))
BASE = {"name": "t", "loop": "disturbance", "task": "wall_wide", "seeds": [0, 1], "methods": ["BC", "MHGP-BDI"]}


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
@pytest.mark.parametrize("quick", [False, True], ids=["full", "quick"])
def test_shipped_configs_resolve(path, quick):
    cfg = load_config(path, quick=quick)
    loop_cfg = DisturbanceLoopConfig if cfg["loop"] == "disturbance" else OnPolicyLoopConfig
    loop_cfg(**cfg["loop_config"])  # every loop key exists
    assert cfg["runs"] and cfg["quick"] is quick


def test_thesis_study_sizes():
    wide = load_config(CONFIGS[[p.stem for p in CONFIGS].index("ch4_wall_wide")])
    assert wide["loop_config"]["demos_per_iteration"] == 2 and wide["loop_config"]["num_iterations"] == 6
    assert len(wide["runs"]) == 9 and len(wide["seeds"]) == 5
    ap = load_config(CONFIGS[[p.stem for p in CONFIGS].index("ch3_aperture")])
    assert ap["loop_config"]["pairs_per_iteration"] == 100 and len(ap["seeds"]) == 10 and len(ap["runs"]) == 7


@pytest.mark.parametrize("task", ["complex", "wide"])
def test_calibrated_demonstrator_studies_differ_from_the_thesis_ones_only_in_the_expert(task):
    """Issue 11's full studies are the chapter-4 ones with κ* = 0.4 (the calibration study's swept value)."""
    by_stem = dict(zip([p.stem for p in CONFIGS], CONFIGS, strict=True))
    base, kappa = (load_config(by_stem[f"ch4_wall_{task}{s}"]) for s in ("", "_kappa"))
    sweep = load_config(by_stem["ch4_demonstrator_calibration"])
    assert kappa["expert"] == {"noise_scale": 0.4} and base.get("expert", {}) == {}
    assert 0.4 in {run["overrides"]["expert"]["noise_scale"] for run in sweep["runs"]}
    for key in ("task", "loop", "seeds", "runs", "loop_config", "task_options"):
        assert kappa[key] == base[key], key


def test_quick_merges_nested_tables():
    raw = {**BASE, "loop_config": {"num_iterations": 6, "test_episodes": 100},
           "quick": {"seeds": [0], "loop_config": {"num_iterations": 2}}}
    cfg = resolve_config(raw, quick=True)
    assert cfg["seeds"] == [0] and cfg["loop_config"] == {"num_iterations": 2, "test_episodes": 100}


@pytest.mark.parametrize(
    "change, message",
    [
        ({"colour": 1}, "unknown keys \\['colour'\\]"),
        ({"loop": "offpolicy"}, "'loop' must be one of"),
        ({"seeds": []}, "'seeds' must be a non-empty list"),
        ({"methods": ["NotAMethod"]}, "unknown disturbance method 'NotAMethod'"),
        ({"methods": [{"method": "BC", "colour": 2}]}, "unknown keys \\['colour'\\]"),
        ({"hyperparameters": {"BC": {"learning_rate": 1}}}, "has no hyperparameter 'learning_rate'"),
        ({"hyperparameters": {"DART": {"lr": 1}}}, "names methods not in 'methods'"),
        ({"methods": ["BC", "BC"]}, "labels must be unique"),
    ],
)
def test_bad_config_names_the_key(change, message):
    with pytest.raises(ValueError, match=message):
        resolve_config({**BASE, **change})


def test_missing_key_and_file(tmp_path):
    with pytest.raises(ValueError, match="missing the key 'task'"):
        resolve_config({k: v for k, v in BASE.items() if k != "task"})
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "none.toml")


def test_command_line_overrides():
    from bdi_ppl.config import parse_overrides

    over = parse_overrides(["loop_config.test_episodes=20", "seeds=[0, 1]", "hyperparameters.BC.activation=relu"])
    assert over == {"loop_config": {"test_episodes": 20}, "seeds": [0, 1],
                    "hyperparameters": {"BC": {"activation": "relu"}}}
    cfg = resolve_config({**BASE, "quick": {"seeds": [0]}}, quick=True, overrides=over)
    assert cfg["seeds"] == [0, 1] and cfg["loop_config"] == {"test_episodes": 20}
    assert cfg["runs"][0]["hyperparameters"] == {"activation": "relu"}
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_overrides(["seeds"])
    with pytest.raises(ValueError, match="unknown keys"):
        resolve_config(BASE, overrides=parse_overrides(["colour=1"]))


def test_sweep_expands_hyperparameters_into_labelled_runs():
    raw = {"name": "t", "loop": "onpolicy", "task": "aperture", "seeds": [0],
           "methods": ["BC", "EnsembleDAgger",
                       {"label": "UCB", "method": "DP-OnIL_UCB", "hyperparameters": {"num_heads": 3}}],
           "sweep": {"chi": [1e-05, 0.001]}}
    cfg = resolve_config(raw)
    assert [r["label"] for r in cfg["runs"]] == ["BC", "EnsembleDAgger chi=1e-05", "EnsembleDAgger chi=0.001",
                                                 "UCB chi=1e-05", "UCB chi=0.001"]
    assert cfg["runs"][4]["hyperparameters"] == {"num_heads": 3, "chi": 0.001} and "overrides" not in cfg["runs"][4]


def test_sweep_over_sections_is_a_product_kept_per_run():
    from bdi_ppl.config import run_sections

    raw = {**BASE, "methods": ["BC"], "loop_config": {"num_iterations": 2}, "expert": {"speed_ratio": 4.0},
           "sweep": {"expert": {"speed_ratio": [2.0, 4.0]}, "loop_config.test_episodes": [5, 7]}}
    cfg = resolve_config(raw)
    assert [r["label"] for r in cfg["runs"]] == [f"BC speed_ratio={r} test_episodes={t}"
                                                 for r in ("2.0", "4.0") for t in (5, 7)]
    sec = run_sections(cfg, cfg["runs"][1])
    assert sec["loop_config"] == {"num_iterations": 2, "test_episodes": 7} and sec["expert"] == {"speed_ratio": 2.0}
    assert cfg["loop_config"] == {"num_iterations": 2}  # the config's own tables are untouched


@pytest.mark.parametrize("sweep, match", [
    ({"chi": 1e-5}, "sweep.chi must be a non-empty list"),
    ({"chi": []}, "sweep.chi must be a non-empty list"),
    ({"nonsense": [1, 2]}, "hyperparameters of none of the config's methods"),
    ({"hyperparameters": {"chi": [1]}}, "must start with one of"),
    ({"loop_config": {"no_such_key": [1]}}, "loop_config has no key 'no_such_key'"),
], ids=["scalar", "empty", "unknown-hyper", "bad-section", "unknown-loop-key"])
def test_bad_sweeps_are_named(sweep, match):
    with pytest.raises(ValueError, match=match):
        resolve_config({**BASE, "sweep": sweep})


def test_unknown_loop_config_key_is_named():
    with pytest.raises(ValueError, match=r"'loop_config' has unknown keys \['test_episode'\]"):
        resolve_config({**BASE, "loop_config": {"test_episode": 3}})


def test_chi_sensitivity_config_is_a_sweep():
    cfg = load_config(CONFIGS[[p.stem for p in CONFIGS].index("ch3_chi_sensitivity")])
    labels = [r["label"] for r in cfg["runs"]]
    assert len(labels) == 10 and "DP-OnIL_UCB chi=0.0003" in labels and "EnsembleDAgger chi=1e-05" in labels
