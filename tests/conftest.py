"""Session fixtures: the shipped quick studies, run once per test session and shared by the study and
figure tests."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

# Hypothesis (tests/test_config_property.py) keeps its caches in the temp dir, not in .hypothesis/ of the checkout
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY", str(Path(tempfile.gettempdir()) / "bdi_ppl-hypothesis"))

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


@pytest.fixture(scope="session")
def quick_study(tmp_path_factory):
    """``quick_study(name) -> run folder`` of ``experiments/<name>.toml`` run with ``--quick``."""
    from bdi_ppl.study import run_study

    done: dict[str, Path] = {}

    def run(name: str) -> Path:
        if name not in done:
            out = tmp_path_factory.mktemp(name) / "run"
            done[name] = run_study(EXPERIMENTS / f"{name}.toml", out=out, quick=True, progress=False)
        return done[name]

    return run
