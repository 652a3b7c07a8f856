"""Session fixtures: the shipped quick studies, run once per test session and shared by the study and
figure tests."""

from __future__ import annotations

import inspect
import os
import re
import tempfile
from pathlib import Path

import pytest

# Hypothesis (tests/test_config_property.py) keeps its caches in the temp dir, not in .hypothesis/ of the checkout
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY", str(Path(tempfile.gettempdir()) / "bdi_ppl-hypothesis"))

#: under pytest-xdist (``make test``: one worker per core) each worker computes single-threaded: the workers already
#: fill the cores, and more threads per worker only contend (torch's batched LU with > 1 thread can even hang)
XDIST_WORKER = os.environ.get("PYTEST_XDIST_WORKER")
if XDIST_WORKER is not None:
    for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        os.environ[_var] = "1"  # before torch / numpy start their thread pools
    import torch

    torch.set_num_threads(1)

EXPERIMENTS = Path(__file__).resolve().parent.parent / "experiments"


@pytest.fixture(scope="session")
def quick_study(tmp_path_factory):
    """``quick_study(name) -> run folder`` of ``experiments/<name>.toml`` run with ``--quick``, once per test run: under
    pytest-xdist the workers share the folders (the first worker to ask runs the study under a file lock, the others
    wait for it and read its folder). Tests read the folders and write what they draw into their own ``tmp_path``."""
    from filelock import FileLock

    from bdi_ppl.study import run_study

    # the workers' base temp dirs (.../popen-gw0, ...) share a parent; without xdist, the session's own dir
    root = tmp_path_factory.getbasetemp() if XDIST_WORKER is None else tmp_path_factory.getbasetemp().parent
    shared = root / "quick_studies"
    shared.mkdir(exist_ok=True)
    done: dict[str, Path] = {}

    def run(name: str) -> Path:
        if name not in done:
            out = shared / name / "run"
            with FileLock(str(shared / f"{name}.lock")):
                if not (out / "summary.md").is_file():  # a finished study writes its table last
                    run_study(EXPERIMENTS / f"{name}.toml", out=out, quick=True, progress=False)
            done[name] = out
        return done[name]

    return run


_STUDY_CALL = re.compile(r"""quick_study\(\s*["']([A-Za-z0-9_]+)["']""")


def _quick_study_of(item: pytest.Item) -> str | None:
    """The quick study a test reads first (``quick_study(name)``): its ``name`` or ``study`` parameter, else the
    first literal name its source passes to ``quick_study``; ``None`` for a test without the fixture."""
    if "quick_study" not in getattr(item, "fixturenames", ()):
        return None
    params = getattr(getattr(item, "callspec", None), "params", {})
    for key in ("name", "study"):
        if isinstance(params.get(key), str):
            return params[key]
    try:
        found = _STUDY_CALL.search(inspect.getsource(item.function))
    except (OSError, TypeError):
        return None
    return found.group(1) if found else None


def _shares_a_module_fixture(item: pytest.Item) -> bool:
    """Whether the test uses a module- or class-scoped fixture (computed once per worker that runs one of its tests)."""
    defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
    return any(d.scope in ("module", "class") for fixturedefs in defs.values() for d in fixturedefs)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under pytest-xdist (``--dist loadgroup``) every test of one quick study runs on the worker that runs the study,
    instead of another worker blocking on its lock; those tests are collected first (grouped by study, in order of
    their first test), so the studies start early and the short tests fill in behind them. The tests of a module that
    share a module- or class-scoped fixture (a hundred expert episodes, a reference study) run on one worker too, so
    that the fixture is computed once, not once per worker; they come next."""
    groups: dict[str, list[pytest.Item]] = {}
    modules: list[pytest.Item] = []
    rest = []
    for item in items:
        name = _quick_study_of(item)
        if name is not None:
            item.add_marker(pytest.mark.xdist_group(f"quick_study:{name}"))
            groups.setdefault(name, []).append(item)
        elif _shares_a_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(f"module:{item.nodeid.split('::')[0]}"))
            modules.append(item)
        else:
            rest.append(item)
    # the long groups first, then the tests that go anywhere fill the workers up evenly
    items[:] = [item for group in groups.values() for item in group] + modules + rest
