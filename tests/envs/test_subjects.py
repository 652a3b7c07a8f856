"""The four simulated demonstrators (bdi_ppl/envs/subjects.py): profiles, the registry hook, config validation."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.config import resolve_config
from bdi_ppl.envs import make_task
from bdi_ppl.envs.experts import make_expert
from bdi_ppl.envs.subjects import SUBJECTS, Subject, get_subject, subject_overrides

ARM = ["ur5e_shaft_reach", "ur5e_shaft_reach_ch3", "ur5e_shaft_reach_ch3_v1", "ur5e_shaft_reach_ch3_v2",
       "ur5e_table_sweep", "ur5e_ring_threading", "ur5e_ring_threading_v1", "ur5e_ring_threading_sim",
       "ur5e_shaft_insertion"]


def test_four_named_profiles_that_differ_in_both_numbers():
    assert list(SUBJECTS) == ["subject_a", "subject_b", "subject_c", "subject_d"]
    assert len({s.slow_scale for s in SUBJECTS.values()}) >= 3
    assert len({s.kappa_scale for s in SUBJECTS.values()}) >= 3
    assert all(s.description for s in SUBJECTS.values())
    assert (SUBJECTS["subject_b"].slow_scale, SUBJECTS["subject_b"].kappa_scale) == (1.0, 1.0)


def test_unknown_subject_lists_the_known_ones():
    with pytest.raises(ValueError, match=r"subject must be one of \['subject_a'.*got 'bob'"):
        get_subject("bob")
    with pytest.raises(ValueError, match="kappa_scale must be a finite number > 0"):
        Subject("x", 1.0, 0.0)


@pytest.mark.parametrize("task", ARM + ["wall_wide"])
@pytest.mark.parametrize("name", list(SUBJECTS))
def test_registry_scales_every_task_expert(task, name):
    env = make_task(task)
    base = make_expert(env, np.random.default_rng(0)).config
    cfg = make_expert(env, np.random.default_rng(0), subject=name).config
    s = SUBJECTS[name]
    assert cfg.slow_speed == pytest.approx(base.slow_speed * s.slow_scale)
    assert cfg.noise_scale == pytest.approx(base.noise_scale * s.kappa_scale)
    assert cfg.fast_speed == base.fast_speed
    env.close()


def test_subject_composes_with_other_expert_options_and_keeps_the_rng():
    env = make_task("ur5e_shaft_reach_ch3")
    cfg = make_expert(env, np.random.default_rng(0), subject="subject_d", noise_scale=0.05).config
    assert cfg.noise_scale == pytest.approx(0.075)
    obs, _ = env.reset(seed=3)
    plain = make_expert(env, np.random.default_rng(7))
    b = make_expert(env, np.random.default_rng(7), subject="subject_b")
    plain.reset(obs), b.reset(obs)
    np.testing.assert_array_equal(plain.act(obs), b.act(obs))  # subject_b is the default expert, same noise draws
    with pytest.raises(ValueError, match="subject must be one of"):
        make_expert(env, np.random.default_rng(0), subject="subject_e")
    env.close()


def test_metaworld_configs_scale_their_slow_factor():
    from bdi_ppl.envs.metaworld_insertion import InsertionExpertConfig

    assert subject_overrides("subject_c", InsertionExpertConfig()) == {"slow_factor": pytest.approx(0.3),
                                                                       "noise_scale": pytest.approx(0.1)}


def test_a_subject_cannot_be_faster_when_slow_than_when_fast():
    from bdi_ppl.envs.arm.ring_threading_expert import RingThreadingExpertConfig

    with pytest.raises(ValueError, match="exceeds the fast speed"):
        subject_overrides("subject_c", RingThreadingExpertConfig(slow_speed=0.1, fast_speed=0.12))


def test_the_subjects_slow_down_differently():
    """Measured on two seeded chapter-3 shaft-reach episodes each: the brisk subject's speed ratio is the highest,
    the cautious one's the lowest, and all succeed."""
    from bdi_ppl.envs.metrics import task_speed_ratio
    from bdi_ppl.envs.rollout import collect

    ratios = {}
    for name in ("subject_a", "subject_c"):
        env = make_task("ur5e_shaft_reach_ch3")
        demos = collect(env, make_expert(env, np.random.default_rng(0), subject=name), 2, np.random.default_rng(1))
        assert demos.success.all()
        ratios[name] = task_speed_ratio(demos, "ur5e_shaft_reach_ch3")
        env.close()
    assert ratios["subject_a"] + 0.05 < ratios["subject_c"]


def test_config_checks_the_subject_before_any_work():
    base = {"name": "t", "loop": "onpolicy", "task": "ur5e_ring_threading", "seeds": [0], "methods": ["BC"]}
    cfg = resolve_config({**base, "sweep": {"expert": {"subject": ["subject_a", "subject_d"]}}})
    assert [r["overrides"]["expert"]["subject"] for r in cfg["runs"]] == ["subject_a", "subject_d"]
    with pytest.raises(ValueError, match=r"expert.subject' of run 'BC subject=bob'.*subject_a"):
        resolve_config({**base, "sweep": {"expert": {"subject": ["subject_a", "bob"]}}})
    with pytest.raises(ValueError, match="expert.subject"):
        resolve_config({**base, "expert": {"subject": 3}})
