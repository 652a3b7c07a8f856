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
def test_user_errors_print_one_line_and_exit_2(args, message, tmp_path):
    from pathlib import Path

    cfg = Path(__file__).resolve().parent.parent / "experiments" / "ch3_aperture.toml"
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nseeds = [0,\n')
    args = [a.format(cfg=cfg, bad=bad, tmp=tmp_path) for a in args]
    out = _cli(*args, "--out", str(tmp_path / "o")) if args[0] == "run" else _cli(*args)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bdi-ppl: error: ") and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "o").exists()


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
    out = _cli("diagnose", "--n", "16", "--groups", "4", "--samples", "10", "--warmup", "10", "--chains", "2",
               "--no-progress", "--out", str(tmp_path / "d"))
    assert out.returncode == 0, out.stderr
    text = (tmp_path / "d" / "report.md").read_text()
    assert "## VI against NUTS" in text and "elpd_loo" in text
