"""The package as users install it: ``python -m build`` makes an sdist and a wheel (the wheel built from the sdist),
the wheel holds the study configs and the figure scripts and not the run folders, and, installed into a fresh venv,
``bdi-ppl`` runs thesis studies by name and draws their figures from outside the checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

from bdi_ppl.resources import config_path, experiments_dir, study_names

ROOT = Path(__file__).resolve().parent.parent


def test_study_names_are_the_checkout_configs():
    assert study_names() == sorted(p.stem for p in (ROOT / "experiments").glob("*.toml"))
    assert config_path("ch4_wall_complex_kappa") == experiments_dir() / "ch4_wall_complex_kappa.toml"
    assert config_path("ch4_wall_wide.toml").is_file()
    with pytest.raises(FileNotFoundError, match="neither a file nor a shipped study name.*ch4_wall_wide"):
        config_path("no_such_study")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        config_path("some/dir/ch4_wall_wide.toml")  # a path is never read as a name


_NOT_COPIED = shutil.ignore_patterns(".git", ".venv", "runs", "studies", "build", "dist", "*.egg-info", "__pycache__",
                                     ".pytest_cache", ".ruff_cache")


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    """``python -m build`` (no isolation: this venv's build backend, nothing downloaded) of a copy of the checkout, as
    a fresh clone has it, so that builds never write into the checkout (nor race under pytest-xdist). The copy's
    ``studies/`` holds one small run folder, which must not be shipped."""
    tree = tmp_path_factory.mktemp("tree") / "bdi_ppl"
    shutil.copytree(ROOT, tree, ignore=_NOT_COPIED)
    (tree / "studies" / "probe").mkdir(parents=True)
    (tree / "studies" / "probe" / "summary.md").write_text("# a run folder\n")
    out = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(out), str(tree)], check=True,
                   capture_output=True, text=True, timeout=600)
    return out


@pytest.fixture(scope="module")
def venv(dist, tmp_path_factory) -> Path:
    """A fresh venv (from the base interpreter) with the wheel installed and nothing else of the checkout; the
    dependencies (torch, pyro, ...) are this venv's, made visible by a ``.pth`` line so nothing is downloaded."""
    where = tmp_path_factory.mktemp("venv") / "venv"
    base = Path(sys._base_executable if hasattr(sys, "_base_executable") else sys.executable)
    subprocess.run([str(base), "-m", "venv", "--without-pip", str(where)], check=True, timeout=300)
    site = Path(subprocess.run([str(where / "bin" / "python"), "-c", "import sysconfig; print(sysconfig."
                                "get_paths()['purelib'])"], check=True, capture_output=True, text=True).stdout.strip())
    (site / "project-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    wheel = next(dist.glob("*.whl"))
    # --ignore-installed: the dependencies' folder holds the checkout's editable install's metadata, which pip must
    # neither take for this wheel nor uninstall
    subprocess.run([sys.executable, "-m", "pip", "--python", str(where / "bin" / "python"), "install", "-q",
                    "--no-deps", "--no-index", "--ignore-installed", str(wheel)], check=True, timeout=300,
                   env=_clean_env())
    return where


def _clean_env() -> dict[str, str]:
    """This process's environment without what would make the checkout importable."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}


def _outside(venv: Path, *args: str, cwd: Path, timeout: int = 1500) -> subprocess.CompletedProcess:
    env = _clean_env()
    env.update(MUJOCO_GL=env.get("MUJOCO_GL", "egl"), OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    out = subprocess.run([str(venv / "bin" / args[0]), *args[1:]], cwd=cwd, env=env, capture_output=True,
                         text=True, timeout=timeout)
    assert out.returncode == 0, f"{args} failed:\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out


def test_sdist_and_wheel_contents(dist):
    names = zipfile.ZipFile(next(dist.glob("*.whl"))).namelist()
    shipped = {n.rsplit("/", 1)[-1][:-5] for n in names if n.startswith("bdi_ppl/experiments/") and n.endswith(".toml")}
    assert shipped == set(study_names())
    assert "paper_figures/__init__.py" in names and "paper_figures/fig4_6.py" in names
    assert not [n for n in names if n.startswith(("studies/", "tests/", "benchmarks/")) or "summary.md" in n]
    with tarfile.open(next(dist.glob("*.tar.gz"))) as sdist:
        members = sdist.getnames()
    assert not [m for m in members if "/studies/" in m or "/runs/" in m]
    assert any(m.endswith("/experiments/ch4_wall_wide.toml") for m in members)


def test_installed_wheel_runs_a_study_by_name_and_draws_its_figures(venv, tmp_path):
    check = _outside(venv, "python", "-c", "import bdi_ppl, paper_figures; print(bdi_ppl.__file__); "
                     "print(paper_figures.__file__)", cwd=tmp_path)
    assert all(str(venv) in line for line in check.stdout.split()), check.stdout  # not the checkout's copy
    _outside(venv, "bdi-ppl", "run", "ch4_wall_wide", "--quick", "--methods", "BC", "--out", "wide", cwd=tmp_path)
    assert (tmp_path / "wide" / "summary.md").is_file()
    figs = _outside(venv, "bdi-ppl", "figures", "wide", "--out", "figs", cwd=tmp_path)
    drawn = [Path(line) for line in figs.stdout.split()]
    assert drawn and all((tmp_path / p if not p.is_absolute() else p).is_file() for p in drawn)


@pytest.mark.slow
def test_installed_wheel_runs_the_demo(venv, tmp_path):
    """``bdi-ppl demo`` (the quick studies of both chapters and their figures) from the installed wheel."""
    out = _outside(venv, "bdi-ppl", "demo", "--out", "demo", cwd=tmp_path, timeout=3600)
    assert (tmp_path / "demo").is_dir() and list((tmp_path / "demo").rglob("*.png")), out.stdout[-2000:]
