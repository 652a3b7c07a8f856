"""A scripted person (pygame events) through both loops, the recording, Minari round trip, aborts, practice,
the CLI. Tiny loops: one initial demo, one iteration, a few pairs; small networks."""

from __future__ import annotations

import json

import numpy as np
import pygame
import pytest

from bdi_ppl.data import Demonstrations
from bdi_ppl.teleop.minari_io import from_minari, to_minari
from bdi_ppl.teleop.recorder import step_timestamps
from bdi_ppl.teleop.session import SessionStopped, run_teleop

TINY_NN = dict(max_epochs=30, precision_max_epochs=30, num_heads=2)


@pytest.fixture(scope="module")
def onpolicy_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("onpolicy")
    o = run_teleop("aperture", "onpolicy", "DP-OnIL_UCB", out, demonstrator="p1", input_kind="scripted",
                   idle_timeout_s=10, loop_options=dict(num_initial_demos=1, num_iterations=1,
                                                        pairs_per_iteration=15, test_episodes=1),
                   hyperparameters=TINY_NN)
    return o


def test_scripted_person_completes_an_onpolicy_dp_onil_run(onpolicy_run):
    o = onpolicy_run
    it = o.metrics["iterations"]
    assert len(it) == 2 and it[1]["expert_pairs"] == 15 and it[1]["interventions"] >= 1
    d = Demonstrations.load(o.recording)
    eps = d.metadata["teleop"]["episodes"]
    assert d.metadata["demonstrator"] == "p1" and d.metadata["method"] == "DP-OnIL_UCB"
    assert [e["handover"] for e in eps] == [False] + [True] * (len(eps) - 1)
    first = d.episode == 0
    assert d.expert_mode[first].all() and d.success[0]  # the initial demonstration: the person throughout
    onp = ~first
    assert d.expert_mode[onp].sum() >= 15 and (~d.expert_mode[onp]).any()  # both modes, handed over
    m = d.expert_mode
    assert np.array_equal(d.actions[m], d.executed_actions[m])  # the person's action was executed
    assert not np.allclose(d.actions[~m], d.executed_actions[~m])  # in auto mode the robot's was
    ts = step_timestamps(d)
    assert np.all(np.diff(ts) >= 0) and ts.shape == (d.num_transitions,)
    assert json.loads((o.folder / "result.json").read_text())["demonstrator"] == "p1"


def test_the_recording_round_trips_through_minari(onpolicy_run, tmp_path):
    d = Demonstrations.load(onpolicy_run.recording)
    assert from_minari(onpolicy_run.minari) == d  # the session's own export
    path = to_minari(d, "bdi_ppl/roundtrip-v0", datasets_path=tmp_path)
    back = from_minari("bdi_ppl/roundtrip-v0", datasets_path=tmp_path)
    assert back == d and path.is_dir()
    import minari

    ds = minari.MinariDataset(path / "data")
    ep = next(iter(ds.iterate_episodes()))
    n0 = int((d.episode == 0).sum())
    assert ep.observations.shape == (n0 + 1, 2) and ep.infos["label"].shape == (n0 + 1, 2)
    assert bool(ep.terminations[-1]) and ep.rewards[-1] == 1.0  # the first episode succeeded


def test_minari_export_refuses_non_contiguous_episodes(onpolicy_run, tmp_path):
    d = Demonstrations.load(onpolicy_run.recording)
    with pytest.raises(ValueError, match="not contiguous"):
        to_minari(d.expert_only(), "bdi_ppl/bad-v0", datasets_path=tmp_path)


def test_disturbance_run_with_a_gamepad_person_sees_the_noise(tmp_path):
    o = run_teleop("aperture", "disturbance", "DART", tmp_path, input_kind="scripted-gamepad", idle_timeout_s=10,
                   loop_options=dict(num_iterations=2, demos_per_iteration=1, final_attempts=0, test_episodes=1),
                   hyperparameters=dict(max_epochs=30))
    d = Demonstrations.load(o.recording)
    assert d.expert_mode.all() and o.metrics["iterations"][1]["mean_disturbance"] > 0
    second = d.episode == d.num_episodes - 1  # demonstrated under DART's injected disturbance
    eps = d.executed_actions[second] - d.actions[second]
    assert np.abs(eps).max() > 0 and np.allclose(d.executed_actions[d.episode == 0], d.actions[d.episode == 0])
    assert from_minari(o.minari) == d


def test_closing_the_window_mid_episode_keeps_the_episode_so_far(tmp_path, monkeypatch):
    from bdi_ppl.teleop import scripted

    calls = {"n": 0}
    real = scripted.ScriptedPerson.__call__

    def quits_later(self):
        calls["n"] += 1
        if calls["n"] == 40:
            pygame.event.post(pygame.event.Event(pygame.QUIT))
        return real(self)

    monkeypatch.setattr(scripted.ScriptedPerson, "__call__", quits_later)
    with pytest.raises(SessionStopped, match="window was closed.*saved in"):
        run_teleop("aperture", "disturbance", "BC", tmp_path, input_kind="scripted", idle_timeout_s=10,
                   loop_options=dict(num_iterations=1, demos_per_iteration=1, test_episodes=0))
    d = Demonstrations.load(tmp_path / "recording.npz")
    entry = d.metadata["teleop"]["episodes"][0]
    assert d.num_episodes == 1 and not d.success[0] and entry["termination"] == "aborted: the window was closed"
    assert 10 < d.num_transitions < 40 and from_minari(tmp_path / "minari" / "bdi_ppl" / "aperture_anonymous-v0") == d


def test_practice_runs_low_to_high_risk_until_five_in_a_row(tmp_path):
    o = run_teleop("aperture", "disturbance", "BC", tmp_path, input_kind="scripted", practice=True,
                   idle_timeout_s=10, export_minari=False,
                   loop_options=dict(num_iterations=1, demos_per_iteration=1, final_attempts=0, test_episodes=0),
                   hyperparameters=dict(max_epochs=10))
    assert [p.name for p in o.practice] == ["open", "wide", "task"] and all(p.passed for p in o.practice)
    d = Demonstrations.load(tmp_path / "practice.npz")
    phases = [e["phase"] for e in d.metadata["teleop"]["episodes"]]
    assert phases[:1] == ["practice:open"] and phases[-1] == "practice:task"
    ok = d.success[[i for i, p in enumerate(phases) if p == "practice:task"]]
    assert ok[-5:].all()


def test_bad_arguments_are_named(tmp_path):
    with pytest.raises(ValueError, match="task must be a 2-D or UR5e task") as e:
        run_teleop("peg_insert_side", "onpolicy", "BC", tmp_path / "new")
    assert "'aperture'" in str(e.value) and "'ur5e_shaft_reach'" in str(e.value)
    assert "peg_insert_side'," not in str(e.value)  # only the tasks teleop supports are listed
    assert not (tmp_path / "new").exists()  # nothing created
    with pytest.raises(ValueError, match="unknown onpolicy method"):
        run_teleop("aperture", "onpolicy", "NoSuchMethod", tmp_path)
    with pytest.raises(ValueError, match="loop_options has unknown key"):
        run_teleop("aperture", "onpolicy", "BC", tmp_path, loop_options={"iterations": 1})
    with pytest.raises(ValueError, match="input_kind"):
        run_teleop("aperture", "onpolicy", "BC", tmp_path, input_kind="tablet")


def test_cli_teleop_and_replay(tmp_path, capsys):
    from bdi_ppl.cli import main

    out = tmp_path / "human1"
    rc = main(["teleop", "--task", "aperture", "--loop", "disturbance", "--method", "BC", "--out", str(out),
               "--input", "scripted", "--idle-timeout", "10", "--set", "loop_config.num_iterations=1",
               "--set", "loop_config.demos_per_iteration=1", "--set", "loop_config.test_episodes=0",
               "--set", "loop_config.final_attempts=0", "--set", "hyperparameters.max_epochs=10"])
    assert rc == 0 and (out / "recording.npz").exists()
    capsys.readouterr()
    assert main(["replay", str(out / "recording.npz")]) == 0
    printed = capsys.readouterr().out
    assert "success" in printed and (out / "recording.png").stat().st_size > 10_000
    dataset = out / "minari" / "bdi_ppl" / "aperture_anonymous-v0"
    assert main(["replay", str(dataset), "--out", str(tmp_path / "m.png")]) == 0
    assert (tmp_path / "m.png").exists()
    with pytest.raises(SystemExit) as e:
        main(["teleop", "--set", "task=aperture"])
    assert e.value.code == 2


def _cli(args, env_update, drop=()):
    import os
    import subprocess
    import sys
    import time

    env = {**os.environ, **env_update}
    for k in drop:
        env.pop(k, None)
    code = "import sys; from bdi_ppl.cli import main; sys.exit(main())"
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=120)
    return p, time.perf_counter() - t


def test_cli_without_a_display_says_so_in_one_line_and_creates_nothing(tmp_path):
    out = tmp_path / "run"
    p, seconds = _cli(["teleop", "--task", "ur5e_shaft_reach", "--out", str(out)], {},
                      drop=("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"))
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("bdi-ppl: error: no display"), p.stderr
    assert "xvfb-run" in lines[0] and "Traceback" not in p.stderr
    assert not out.exists()
    assert seconds < 20  # about 0.7 s on an idle machine: nothing but the CLI's imports runs


def test_cli_checks_the_task_and_the_gamepad_before_making_the_run_folder(tmp_path):
    out = tmp_path / "run"
    p, _ = _cli(["teleop", "--task", "nonexistent", "--out", str(out)], {"SDL_VIDEODRIVER": "dummy"})
    assert p.returncode == 2 and "--task must be a 2-D or UR5e task" in p.stderr and "'aperture'" in p.stderr
    assert "peg_insert_side" not in p.stderr and not out.exists()
    p, _ = _cli(["teleop", "--task", "aperture", "--input", "gamepad", "--out", str(out)],
                {"SDL_VIDEODRIVER": "dummy", "SDL_JOYSTICK_DEVICE": ""})
    assert p.returncode == 2 and "--input gamepad: no gamepad found" in p.stderr and not out.exists()
