"""The console entry point: every subcommand has --help."""

from __future__ import annotations

import subprocess
import sys

import pytest

from bdi_ppl.cli import build_parser


@pytest.mark.parametrize("sub", ["demo", "run", "figures", "bench"])
def test_every_subcommand_has_help(sub, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args([sub, "--help"])
    assert e.value.code == 0
    assert sub in capsys.readouterr().out


def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "bdi_ppl.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for sub in ("demo", "run", "figures", "bench"):
        assert sub in out.stdout
