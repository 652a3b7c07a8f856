"""The study runner: run folders, resume (finished pairs are skipped, nothing is lost), reproducibility."""

from __future__ import annotations

import json

import pytest

from bdi_ppl import pair, study
from bdi_ppl.study import load_results, result_path, run_study

CONFIG = """
name = "tiny"
loop = "onpolicy"
task = "aperture"
seeds = [0, 1]
methods = ["DAgger", "HG-DAgger"]
[loop_config]
num_initial_demos = 1
pairs_per_iteration = 20
num_iterations = 1
test_episodes = 2
[hyperparameters.DAgger]
max_epochs = 20
[hyperparameters.HG-DAgger]
max_epochs = 20
"""


@pytest.fixture
def config(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(CONFIG)
    return path


def test_run_folder_contents(config, tmp_path, capsys):
    out = run_study(config, out=tmp_path / "run", progress=False)
    assert "| DAgger | 2 |" in capsys.readouterr().out
    cfg = json.loads((out / "config.json").read_text())
    meta = json.loads((out / "meta.json").read_text())
    assert cfg["seeds"] == [0, 1] and meta["package_version"] and "git_commit" in meta and meta["torch"]
    _, results = load_results(out)
    assert len(results) == 4
    r = json.loads(result_path(out, "DAgger", 0).read_text())
    assert r["hyperparameters"]["max_epochs"] == 20 and r["hyperparameters"]["delta0"] == 0.5
    assert (out / "summary.md").read_text().startswith("## tiny")
    assert (result_path(out, "DAgger", 0).with_suffix("") / "maps.npz").exists()


def test_resume_skips_finished_pairs_and_reproduces_lost_ones(config, tmp_path, monkeypatch):
    out = tmp_path / "run"
    run_study(config, out=out, methods=["DAgger"], progress=False)  # an "interrupted" study: half done
    first = json.loads(result_path(out, "DAgger", 1).read_text())
    result_path(out, "DAgger", 1).unlink()  # lost before it was written
    calls = []
    real = pair.run_one

    def counting(cfg, run, seed, artifact_dir=None):
        calls.append((run["label"], seed))
        return real(cfg, run, seed, artifact_dir)

    monkeypatch.setattr(pair, "run_one", counting)
    run_study(config, out=out, progress=False)
    assert sorted(calls) == [("DAgger", 1), ("HG-DAgger", 0), ("HG-DAgger", 1)]  # DAgger seed 0 was kept
    again = json.loads(result_path(out, "DAgger", 1).read_text())
    for key in ("onpolicy_success", "autonomous_success", "interventions", "expert_actions"):
        assert again[key] == first[key]  # same seed, same result
    calls.clear()
    run_study(config, out=out, progress=False)
    assert calls == []


def test_resume_clears_the_marker_of_a_pair_whose_result_was_written_before_a_kill(config, tmp_path):
    """SIGKILL can land between a pair's result and the removal of its running marker; the next run clears it."""
    from bdi_ppl.run_folder import mark_running, marker_path, study_status

    out = run_study(config, out=tmp_path / "run", methods=["DAgger"], seeds=[0], progress=False)
    mark_running(out, "DAgger", 0, driver_pid=2**22 + 1)  # as the killed driver left it: result and marker
    assert marker_path(out, "DAgger", 0).exists()
    plan = study.plan_study(config, out=out)
    assert not marker_path(out, "DAgger", 0).exists()
    assert ("DAgger", 0) in study_status(out).done and len(plan.todo) == 3


def test_bad_arguments_are_named(config, tmp_path):
    with pytest.raises(ValueError, match="methods: 'BC' is not in the config"):
        run_study(config, out=tmp_path / "r", methods=["BC"], progress=False)
    with pytest.raises(ValueError, match="seeds: 7 is not in the config"):
        run_study(config, out=tmp_path / "r", seeds=[7], progress=False)
    other = tmp_path / "other.toml"
    other.write_text(CONFIG.replace("seeds = [0, 1]", "seeds = [0]"))
    run_study(other, out=tmp_path / "r2", progress=False)
    with pytest.raises(ValueError, match="holds a different config"):
        run_study(config, out=tmp_path / "r2", progress=False)


def test_resume_refuses_a_folder_whose_registry_hyperparameters_changed(config, tmp_path, monkeypatch):
    """The folder stores the study config, not the registry's defaults: a changed default of a method with
    finished pairs would mix two versions of it in one folder, so resuming is refused, naming run and key."""
    import dataclasses

    from bdi_ppl import methods

    out = run_study(config, out=tmp_path / "run", seeds=[0], progress=False)
    spec = methods.get_method("onpolicy", "DAgger")
    changed = dataclasses.replace(spec, defaults={**spec.defaults, "delta0": 0.25})
    monkeypatch.setitem(methods._REGISTRY["onpolicy"], "DAgger", changed)
    with pytest.raises(ValueError, match=r"run 'DAgger' was run with other registry hyperparameters .*delta0"):
        study.plan_study(config, out=out)
    monkeypatch.setitem(methods._REGISTRY["onpolicy"], "DAgger", spec)
    assert study.plan_study(config, out=out).todo  # unchanged: seed 1 still to run


def test_methods_picks_every_sweep_point_of_a_method(config, tmp_path):
    swept = tmp_path / "swept.toml"
    swept.write_text(CONFIG + '[sweep]\nexpert = { noise_scale = [0.2, 0.4] }\n')
    plan = study.plan_study(swept, out=tmp_path / "r", methods=["DAgger"])
    assert sorted({run["label"] for run, _ in plan.todo}) == ["DAgger noise_scale=0.2", "DAgger noise_scale=0.4"]
    plan = study.plan_study(swept, out=tmp_path / "r", methods=["DAgger noise_scale=0.4"])
    assert [(run["label"], s) for run, s in plan.todo] == [("DAgger noise_scale=0.4", 0), ("DAgger noise_scale=0.4", 1)]
    with pytest.raises(ValueError, match="methods: 'DAgg' is not in the config"):
        study.plan_study(swept, out=tmp_path / "r2", methods=["DAgg"])
