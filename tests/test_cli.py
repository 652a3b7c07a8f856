"""The console entry point: every subcommand has --help."""

from __future__ import annotations

import subprocess
import sys

import pytest

from bdi_ppl.cli import build_parser


@pytest.mark.parametrize("sub", ["demo", "run", "status", "figures", "bench", "diagnose", "sbc", "teleop", "replay"])
def test_every_subcommand_has_help(sub, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([sub, "--help"])
    assert e.value.code == 0
    assert sub in capsys.readouterr().out


def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "bdi_ppl.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for sub in ("demo", "run", "status", "figures", "bench"):
        assert sub in out.stdout


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "bdi_ppl.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


@pytest.mark.parametrize("args, message", [
    (["run", "no/such/config.toml"], "config no/such/config.toml does not exist"),
    (["run", "{cfg}", "--methods", "NoSuchMethod"], "methods: 'NoSuchMethod' is not in the config"),
    (["run", "{cfg}", "--set", "nonsense=1"], "config has unknown keys ['nonsense']"),
    (["run", "{bad}"], "malformed TOML"),
    (["run", "{cfg}", "--workers", "0"], "--workers must be at least 1"),
    (["run", "{cfg}", "{bad}"], "--out names one run folder: give one config, or --out-dir for several"),
    (["status", "{tmp}"], "is not a run folder"),
    (["figures", "{tmp}"], "is not a run folder"),
    (["bench", "no_such_benchmark"], "no benchmark named 'no_such_benchmark'"),
    (["sbc", "--draws", "98", "--out", "{tmp}/o"], "draws + 1 must be divisible by bins = 10"),
    (["sbc", "--replications", "0", "--out", "{tmp}/o"], "replications must be an integer ≥ 1"),
    (["diagnose", "--n", "12", "--groups", "3", "--out", "{tmp}/o"], "num_groups must be an even integer"),
], ids=["missing-config", "unknown-method", "unknown-key", "malformed-toml", "zero-workers", "two-configs-one-out",
        "status-not-a-run",
        "figures-not-a-run", "unknown-bench", "sbc-draws", "sbc-replications",
        "diagnose-odd-groups"])
def test_user_errors_print_one_line_and_exit_2(args, message, tmp_path, capsys):
    """In-process (the same ``main`` the console script calls; ``test_console_script_help`` and
    ``test_debug_shows_the_traceback`` run the real process): status 2, one ``bdi-ppl: error:`` line, no traceback,
    no run folder."""
    from pathlib import Path

    from bdi_ppl.cli import main

    cfg = Path(__file__).resolve().parent.parent / "experiments" / "ch3_aperture.toml"
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nseeds = [0,\n')
    args = [a.format(cfg=cfg, bad=bad, tmp=tmp_path) for a in args]
    with pytest.raises(SystemExit) as e:
        main([*args, "--out", str(tmp_path / "o")] if args[0] == "run" else args)
    err = capsys.readouterr().err
    assert e.value.code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bdi-ppl: error: ") and message in lines[0], err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


def test_debug_shows_the_traceback(tmp_path):
    out = _cli("--debug", "run", str(tmp_path / "missing.toml"))
    assert out.returncode != 0 and "Traceback" in out.stderr and "does not exist" in out.stderr


def test_sbc_writes_its_report_and_resumes(tmp_path, capsys):
    from bdi_ppl.cli import main

    args = ["sbc", "--replications", "2", "--draws", "9", "--n", "12", "--no-progress", "--out", str(tmp_path / "s")]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "R = 2 replications, L = 9 draws, n = 12 inputs" in out and "| pi_max |" in out
    assert sorted(p.name for p in (tmp_path / "s" / "reps").iterdir()) == ["rep_00000.json", "rep_00001.json"]
    before = (tmp_path / "s" / "reps" / "rep_00000.json").stat().st_mtime_ns
    assert main(args) == 0  # a rerun resumes: nothing is refitted
    assert (tmp_path / "s" / "reps" / "rep_00000.json").stat().st_mtime_ns == before


def test_a_closed_pipe_is_not_a_traceback(monkeypatch, tmp_path):
    """``bdi-ppl status RUN | head``: the reader closing the pipe ends the command quietly (status 141)."""
    import bdi_ppl.cli as cli

    def closed(args):
        raise BrokenPipeError

    monkeypatch.setattr(cli, "_status", closed)
    out = tmp_path / "stdout"
    with open(out, "w") as fh:
        monkeypatch.setattr("sys.stdout", fh)
        import os
        saved = os.dup(1)
        try:
            assert cli.main(["status", str(tmp_path)]) == 141
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def test_diagnose_with_one_assignment_per_group(tmp_path):
    """``bdi-ppl diagnose --groups``: the NUTS reference and the report for a grouped fit, end to end (tiny)."""
    from bdi_ppl.cli import main

    assert main(["diagnose", "--n", "16", "--groups", "4", "--samples", "10", "--warmup", "10", "--chains", "2",
                 "--no-progress", "--out", str(tmp_path / "d")]) == 0
    text = (tmp_path / "d" / "report.md").read_text()
    assert "## VI against NUTS" in text and "elpd_loo" in text


def _wrong_files(tmp) -> None:
    """Files of the wrong kind or shape for each command that reads one (issue 37), in ``tmp``."""
    import json
    import pickle

    import numpy as np

    (tmp / "pickled.npz").write_bytes(pickle.dumps({"S": [[0.0]], "A": [[0.0]]}))
    np.save(tmp / "one_array.npy", np.zeros((4, 1)))
    np.savez(tmp / "objects.npz", S=np.array([{"a": 1}, {"b": 2}], dtype=object), A=np.zeros((2, 1)))
    np.savez(tmp / "no_actions.npz", S=np.zeros((4, 1)))
    np.savez(tmp / "two_d.npz", S=np.zeros((4, 2)), A=np.zeros((4, 1)))
    np.savez(tmp / "text_states.npz", S=np.array(["a", "b"]), A=np.zeros((2, 1)))
    (tmp / "notes.npz").write_text("not an archive\n")
    (tmp / "notes.json").write_text("{}\n")
    (tmp / "binary.toml").write_bytes(b"\xff\xfe\x00binary")
    (tmp / "config_dir").mkdir()
    (tmp / "hyper.toml").write_text('name = "h"\nloop = "onpolicy"\ntask = "aperture"\nseeds = [0]\nmethods = ["BC"]\n'
                                    "hyperparameters = 5\n")
    (tmp / "a_file").write_text("")
    run = {"name": "x", "loop": "onpolicy", "task": "aperture", "seeds": [0], "runs": [{"label": "BC", "method": "BC"}]}
    for name, config in (("garbled", "{ not json"), ("a_list", "[1, 2]"), ("no_runs", json.dumps({**run, "runs": 3})),
                         ("bad_result", json.dumps(run)), ("bad_artifact", json.dumps(run))):
        (tmp / name).mkdir()
        (tmp / name / "config.json").write_text(config)
    (tmp / "bad_result" / "results" / "BC").mkdir(parents=True)
    (tmp / "bad_result" / "results" / "BC" / "seed0.json").write_text("[]")
    (tmp / "bad_artifact" / "results" / "BC" / "seed0").mkdir(parents=True)
    (tmp / "bad_artifact" / "results" / "BC" / "seed0.json").write_text(json.dumps({"label": "BC", "seed": 0}))
    (tmp / "bad_artifact" / "results" / "BC" / "seed0" / "maps.npz").write_text("not an archive")


@pytest.mark.parametrize("args, message", [
    (["diagnose", "--data", "{tmp}/pickled.npz"], "--data {tmp}/pickled.npz is not an .npz array archive"),
    (["diagnose", "--data", "{tmp}/one_array.npy"], "is not an .npz array archive"),
    (["diagnose", "--data", "{tmp}/objects.npz"], "holds object (pickled) arrays; only numeric arrays are read"),
    (["diagnose", "--data", "{tmp}/no_actions.npz"], "has no array(s) ['A'] (it holds ['S'])"),
    (["diagnose", "--data", "{tmp}/text_states.npz"], "array S must be numeric"),
    (["diagnose", "--data", "{tmp}/missing.npz"], "--data {tmp}/missing.npz does not exist"),
    (["diagnose", "--data", "{tmp}/two_d.npz", "--points", "1", "2", "3"], "--points must hold P states of Q = 2"),
    (["replay", "{tmp}/notes.npz"], "path {tmp}/notes.npz is not an .npz array archive"),
    (["replay", "{tmp}/no_actions.npz"], "is not a Demonstrations file"),
    (["replay", "{tmp}/notes.json"], "is neither a .npz recording nor a Minari dataset folder"),
    (["figures", "{tmp}/garbled"], "{tmp}/garbled/config.json is not a run folder's config.json: not a JSON file"),
    (["figures", "{tmp}/a_list"], "config.json is not a run folder's config.json: it holds a JSON list"),
    (["figures", "{tmp}/bad_result"], "seed0.json is not a pair's result (seed<k>.json): it holds a JSON list"),
    (["figures", "{tmp}/bad_artifact"], "maps.npz is not an .npz array archive"),
    (["status", "{tmp}/no_runs"], "config.json is not a run folder's config.json: its 'runs' is missing or not a list"),
    (["status", "{tmp}/bad_result"], "seed0.json is not a pair's result"),
    (["run", "{tmp}/config_dir"], "config {tmp}/config_dir is a folder, not a TOML file"),
    (["run", "{tmp}/binary.toml"], "is not a TOML file (not UTF-8 text)"),
    (["run", "{tmp}/hyper.toml"], "config key 'hyperparameters' must be a table; got 5"),
    (["run", "{cfg}", "--out", "{tmp}/a_file"], "out folder {tmp}/a_file is a file, not a folder"),
    (["run", "{cfg}", "--set", "loop_config.num_iterations=\"five\""],
     "[loop_config] num_iterations = 'five': num_iterations must be an integer ≥ 1; got 'five'"),
    (["run", "{cfg}", "--set", "hyperparameters.DAgger.lr=-1"], "[hyperparameters.DAgger] lr = -1 (method 'DAgger')"),
], ids=lambda v: None if isinstance(v, list) else v[:40])
def test_files_and_values_of_the_wrong_kind_are_one_line_and_exit_2(args, message, tmp_path, capsys):
    """Every command that reads a user file answers one of the wrong kind or shape, and ``run`` a value its
    method or loop refuses, with one line and status 2, and writes nothing (in-process: the same ``main``)."""
    from pathlib import Path

    from bdi_ppl.cli import main

    _wrong_files(tmp_path)
    cfg = Path(__file__).resolve().parent.parent / "experiments" / "ch3_aperture.toml"
    args = [a.format(cfg=cfg, tmp=tmp_path) for a in args]
    out = [] if "--out" in args else ["--out", str(tmp_path / "o")]
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    with pytest.raises(SystemExit) as e:
        main(args + (out if args[0] in ("run", "diagnose", "replay", "figures") else []))
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1 and err[0].startswith("bdi-ppl: error: "), err
    assert message.format(tmp=tmp_path) in err[0], err
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before  # nothing written
