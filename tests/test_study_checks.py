"""Plan-time checks of a config's values (issue 37): a value its method, loop, task or expert would refuse is
refused by ``plan_study`` with one line naming the key, the method and the value, before anything is written."""

from __future__ import annotations

import pytest

from bdi_ppl import study
from bdi_ppl.study_checks import ConfigValueError, check_study_values

DISTURBANCE = """
name = "d"
loop = "disturbance"
task = "wall_wide"
seeds = [0]
methods = ["BC", "MHGP-BDI"]
[loop_config]
final_attempts = 2
"""
ONPOLICY = """
name = "o"
loop = "onpolicy"
task = "aperture"
seeds = [0]
methods = ["DAgger", "ThriftyDAgger", "DP-OnIL_UCB"]
[loop_config]
test_episodes = 2
"""


def _plan(tmp_path, text: str):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return study.plan_study(path, out=tmp_path / "run")


CASES = [
    # the two cases
    (DISTURBANCE, '[loop_config]\nnum_iterations = "five"',
     "[loop_config] num_iterations = 'five': num_iterations must be an integer ≥ 1; got 'five'"),
    (DISTURBANCE, "[hyperparameters.BC]\nlr = -1", "[hyperparameters.BC] lr = -1 (method 'BC'): lr must be"),
    # a loop value of each type
    (DISTURBANCE, '[loop_config]\ntest_every_iteration = "yes"', "[loop_config] test_every_iteration = 'yes'"),
    (ONPOLICY, "[loop_config]\nkeep_test_trajectories = -1", "[loop_config] keep_test_trajectories = -1"),
    # hyperparameters of every kind of learner the registry builds
    (DISTURBANCE, "[hyperparameters.BC]\nhidden = []", "[hyperparameters.BC] hidden = [] (method 'BC')"),
    (DISTURBANCE, '[hyperparameters.BC]\nactivation = "swish"', "activation = 'swish' (method 'BC')"),
    (DISTURBANCE, "[hyperparameters.MHGP-BDI]\nnum_components = 0", "num_components = 0 (method 'MHGP-BDI')"),
    (DISTURBANCE, '[hyperparameters.MHGP-BDI]\nselect = "nearest"', "select = 'nearest' (method 'MHGP-BDI')"),
    (DISTURBANCE, '[hyperparameters.MHGP-BDI]\ninject = "yes"', "inject = 'yes' (method 'MHGP-BDI')"),
    (ONPOLICY, "[hyperparameters.DAgger]\ndelta0 = 1.5", "[hyperparameters.DAgger] delta0 = 1.5 (method 'DAgger')"),
    (ONPOLICY, "[hyperparameters.DAgger]\ngate_hold = -2", "gate_hold = -2 (method 'DAgger'): gate_hold must"),
    (ONPOLICY, "[hyperparameters.ThriftyDAgger]\nq_gamma = 0", "q_gamma = 0 (method 'ThriftyDAgger'): gamma must"),
    (ONPOLICY, "[hyperparameters.ThriftyDAgger]\nrisk_quantile = 2.0", "risk_quantile = 2.0 (method 'ThriftyDAgger')"),
    (ONPOLICY, "[hyperparameters.DP-OnIL_UCB]\nprecision_dims = []", "precision_dims = [] (method 'DP-OnIL_UCB')"),
    (ONPOLICY, "[hyperparameters.DP-OnIL_UCB]\nchi_quantile = nan", "chi_quantile = nan (method 'DP-OnIL_UCB')"),
    (ONPOLICY, '[hyperparameters.DP-OnIL_UCB]\nchi = "high"', "chi = 'high' (method 'DP-OnIL_UCB')"),
    (ONPOLICY, "[hyperparameters.DP-OnIL_UCB]\nprecision_lr = 0.0", "precision_lr = 0.0 (method 'DP-OnIL_UCB')"),
    # task options and expert options
    (DISTURBANCE, "[task_options]\nmax_steps = 0", "[task_options] max_steps = 0: max_steps must be an integer ≥ 1"),
    (DISTURBANCE, "[task_options]\nwalls_colour = 1", "[task_options] walls_colour = 1: unknown layout field"),
    (ONPOLICY, "[expert]\nnoise_scale = -0.1", "[expert] noise_scale = -0.1: noise_scale must be"),
    (ONPOLICY, '[expert]\nroute_choice = "best"', "[expert] route_choice = 'best': route_choice must be one of"),
    # where the value is set: a sweep, a methods entry
    (DISTURBANCE, "[sweep]\nlr = [0.01, -0.01]", "sweep.lr = -0.01 (method 'BC', run 'BC lr=-0.01')"),
    (DISTURBANCE, "[sweep]\nloop_config.max_failures = [2, -1]",
     "sweep.loop_config.max_failures = -1 (run 'BC max_failures=-1')"),
    (DISTURBANCE.replace('methods = ["BC", "MHGP-BDI"]',
                         'methods = [{label = "BC-small", method = "BC", hyperparameters = {batch_size = 0}}]'),
     "", "methods entry 'BC-small': hyperparameters.batch_size = 0 (method 'BC', run 'BC-small')"),

]


@pytest.mark.parametrize("base, extra, message", CASES, ids=[m.split(":")[0][:50] for _, _, m in CASES])
def test_a_refused_value_is_named_before_anything_is_written(tmp_path, base, extra, message):
    if extra.startswith("[loop_config]"):  # into the base's own table (TOML defines a table once)
        text = base.replace("[loop_config]\n", extra + "\n")
    else:
        text = base + extra + "\n"
    with pytest.raises(ConfigValueError) as e:
        _plan(tmp_path, text)
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)
    assert not (tmp_path / "run").exists()


def test_the_key_refused_on_its_own_is_named_among_several(tmp_path):
    """Of several keys set in one table, the one named is the one its constructor refuses (the others are fine)."""
    with pytest.raises(ConfigValueError, match=r"^\[hyperparameters.BC\] weight_decay = -1.0 \(method 'BC'\)"):
        _plan(tmp_path, DISTURBANCE + "[hyperparameters.BC]\nlr = 0.1\nmax_epochs = 3\nweight_decay = -1.0\n")


def test_valid_values_plan_and_nothing_is_fitted_or_rolled_out(tmp_path, monkeypatch):
    """The checks build the learners, loop config, env and expert, and fit or run none of them."""
    from bdi_ppl.envs import rollout
    from bdi_ppl.mhgp.model import MHGP
    from bdi_ppl.models.ensemble import BatchedPolicy

    def forbidden(*args, **kwargs):
        raise AssertionError("plan time must not fit or roll out")

    for target, name in ((BatchedPolicy, "fit"), (MHGP, "fit"), (rollout, "run_episode")):
        monkeypatch.setattr(target, name, forbidden)
    plan = _plan(tmp_path, ONPOLICY + "[hyperparameters.DAgger]\nlr = 0.01\n[expert]\nnoise_scale = 0.2\n")
    assert len(plan.todo) == 3 and (tmp_path / "run" / "config.json").exists()
    (tmp_path / "d.toml").write_text(DISTURBANCE + "[task_options]\nmax_steps = 300\n")
    assert len(study.plan_study(tmp_path / "d.toml", out=tmp_path / "run3").todo) == 2


def test_every_shipped_config_passes_its_plan_time_checks():
    """Full and quick: what the study configs in experiments/ set is accepted by what they name."""
    from pathlib import Path

    from bdi_ppl.config import load_config

    configs = sorted((Path(__file__).parent.parent / "experiments").glob("*.toml"))
    assert len(configs) > 20
    for path in configs:
        for quick in (False, True):
            check_study_values(load_config(path, quick=quick))


def test_a_suite_with_one_bad_config_creates_no_folder(tmp_path, capsys):
    """``bdi-ppl run good.toml bad.toml --out-dir D``: every config is checked before any run folder is created."""
    from bdi_ppl.cli import main

    (tmp_path / "good.toml").write_text(ONPOLICY)
    (tmp_path / "bad.toml").write_text(DISTURBANCE.replace("final_attempts = 2", "final_attempts = -1"))
    with pytest.raises(SystemExit) as e:
        main(["run", str(tmp_path / "good.toml"), str(tmp_path / "bad.toml"), "--out-dir", str(tmp_path / "D")])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and "bad.toml: [loop_config] final_attempts = -1" in err[0], err
    assert not (tmp_path / "D").exists()
