"""Parallel studies: a pair's numbers do not depend on the backend or the number of workers; a killed
runner loses at most its running pairs and a rerun completes the folder bit for bit; a pair that raises
is recorded with its traceback and does not stop the others."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bdi_ppl import pair, study
from bdi_ppl.executors import make_backend
from bdi_ppl.run_folder import failed_path, marker_path, result_path, run_folders, study_status
from bdi_ppl.study import load_results, run_study

CONFIG = """
name = "tiny"
loop = "onpolicy"
task = "aperture"
seeds = [0, 1, 2]
methods = ["DAgger", "HG-DAgger"]
[loop_config]
num_initial_demos = 1
pairs_per_iteration = 20
num_iterations = 2
test_episodes = 3
[hyperparameters.DAgger]
max_epochs = 20
[hyperparameters.HG-DAgger]
max_epochs = 20
"""
PAIRS = [(label, seed) for label in ("DAgger", "HG-DAgger") for seed in (0, 1, 2)]
TIMING = {"wall_seconds", "cpu_seconds", "worker", "fit_seconds"}


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    path.write_text(CONFIG)
    return path


@pytest.fixture(scope="module")
def clean(config, tmp_path_factory):
    """The reference: every pair one after another in this process."""
    return run_study(config, out=tmp_path_factory.mktemp("clean") / "run", workers=1, progress=False,
                     print_table=False)


def _numbers(d):
    """A result without its timing and worker fields."""
    if isinstance(d, dict):
        return {k: _numbers(v) for k, v in d.items() if k not in TIMING}
    if isinstance(d, list):
        return [_numbers(x) for x in d]
    return d


def _assert_same_folder(a: Path, b: Path) -> None:
    for label, seed in PAIRS:
        ra, rb = result_path(a, label, seed), result_path(b, label, seed)
        assert _numbers(json.loads(ra.read_text())) == _numbers(json.loads(rb.read_text())), (label, seed)
        files_a = sorted(p.name for p in ra.with_suffix("").iterdir())
        assert files_a == sorted(p.name for p in rb.with_suffix("").iterdir()) and files_a
        for name in files_a:
            with np.load(ra.with_suffix("") / name) as za, np.load(rb.with_suffix("") / name) as zb:
                assert sorted(za.files) == sorted(zb.files)
                for key in za.files:
                    np.testing.assert_array_equal(za[key], zb[key], err_msg=f"{label} seed {seed} {name}:{key}")
    assert (a / "summary.md").read_text() == (b / "summary.md").read_text()


def test_two_workers_give_the_same_numbers_as_one(config, clean, tmp_path):
    out = run_study(config, out=tmp_path / "run", workers=2, progress=False, print_table=False)
    _assert_same_folder(clean, out)
    workers = {json.loads(result_path(out, label, s).read_text())["worker"]["pid"] for label, s in PAIRS}
    assert os.getpid() not in workers and len(workers) == 2  # ran in two other processes


def test_ray_backend_gives_the_same_numbers(config, clean, tmp_path):
    import ray

    out = run_study(config, out=tmp_path / "run", workers=2, backend="ray", progress=False, print_table=False)
    assert not ray.is_initialized()  # the local instance it started is shut down
    _assert_same_folder(clean, out)
    assert {json.loads(result_path(out, lab, s).read_text())["worker"]["backend"] for lab, s in PAIRS} == {"ray"}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_sigkill_loses_only_running_pairs_and_a_rerun_completes_bit_for_bit(config, clean, tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "bdi_ppl.cli", "run", str(config), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while not list(out.glob("results/*/seed*[0-9].json")) and time.time() < deadline:
        time.sleep(0.02)
    markers = [json.loads(p.read_text()) for p in out.glob("results/*/*.running.json")]
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = {p: p.read_bytes() for p in out.glob("results/*/seed*[0-9].json")}
    assert 1 <= len(done_before) < len(PAIRS), "the kill should land mid-study"
    for m in markers:  # the workers die with their driver (PR_SET_PDEATHSIG)
        for _ in range(100):
            if not _alive(m["worker_pid"]):
                break
            time.sleep(0.05)
        assert not _alive(m["worker_pid"])
    st = study_status(out)
    assert len(st.done) == len(done_before) and not st.running and len(st.pending) == len(PAIRS) - len(done_before)
    # the rerun resumes in this process (one worker: the same numbers, without starting three more interpreters)
    run_study(config, out=out, workers=1, progress=False, print_table=False)
    for p, data in done_before.items():
        assert p.read_bytes() == data  # finished pairs were kept, not redone
    _assert_same_folder(clean, out)
    assert not list(out.glob("results/*/*.running.json"))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_keeps_finished_pairs_and_clears_running_markers(config, clean, tmp_path, sig):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "bdi_ppl.cli", "run", str(config), "--out", str(out), "--workers", "2"]
    # a shell starts background jobs with SIGINT ignored and children inherit that (so would `bdi-ppl run`,
    # which then rightly ignores Ctrl-C): give the child the default disposition, as a terminal would
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 240
    while not list(out.glob("results/*/seed*[0-9].json")) and time.time() < deadline:
        time.sleep(0.02)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "rerun to resume" in err
    assert not list(out.glob("results/*/*.running.json"))
    assert 1 <= len(study_status(out).done) < len(PAIRS)
    run_study(config, out=out, workers=1, progress=False, print_table=False)  # resumes, as above
    _assert_same_folder(clean, out)


def test_a_failing_pair_is_recorded_and_does_not_stop_the_others(config, tmp_path, monkeypatch):
    real = pair.run_one

    def flaky(cfg, run, seed, artifact_dir=None):
        if (run["label"], seed) == ("DAgger", 1):
            raise RuntimeError("simulated bug in one pair")
        return real(cfg, run, seed, artifact_dir)

    monkeypatch.setattr(pair, "run_one", flaky)
    out = run_study(config, out=tmp_path / "run", progress=False, print_table=False)
    _, results = load_results(out)
    assert sorted((r["label"], r["seed"]) for r in results) == sorted(set(PAIRS) - {("DAgger", 1)})
    failed = json.loads(failed_path(out, "DAgger", 1).read_text())
    assert "RuntimeError: simulated bug in one pair" in failed["traceback"] and "flaky" in failed["traceback"]
    assert "DAgger seed 1" in (out / "summary.md").read_text()
    st = study_status(out)
    assert [(f["label"], f["seed"]) for f in st.failed] == [("DAgger", 1)] and len(st.done) == 5
    assert "simulated bug in one pair" in st.format()
    monkeypatch.setattr(pair, "run_one", real)
    run_study(config, out=out, progress=False, print_table=False)  # a rerun retries the failed pair
    assert result_path(out, "DAgger", 1).exists() and not failed_path(out, "DAgger", 1).exists()


def test_status_reports_running_pairs_by_whom_and_an_eta(config, clean, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(clean, out)
    for label, seed in [("HG-DAgger", 1), ("HG-DAgger", 2)]:
        result_path(out, label, seed).unlink()
    (out / "runner.json").write_text(json.dumps({"workers": 2}))
    since = time.time() - 1.0
    marker_path(out, "HG-DAgger", 1).write_text(json.dumps(
        {"label": "HG-DAgger", "seed": 1, "since": since, "driver_host": os.uname().nodename,
         "driver_pid": os.getpid(), "worker_host": "nodeA", "worker_pid": 4242}))
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    marker_path(out, "HG-DAgger", 2).write_text(json.dumps(
        {"label": "HG-DAgger", "seed": 2, "since": since, "driver_host": os.uname().nodename,
         "driver_pid": dead.pid}))
    st = study_status(out)
    assert len(st.done) == 4 and [r["seed"] for r in st.running] == [1]
    assert st.pending == [("HG-DAgger", 2)] and st.interrupted == [("HG-DAgger", 2)]
    mean = np.mean([json.loads(result_path(out, lab, s).read_text())["wall_seconds"] for lab, s in st.done
                    if lab == "HG-DAgger"])  # per method: a pair counts at its own method's mean
    assert st.eta_seconds == pytest.approx((mean + max(0.0, mean - 1.0)) / 2, rel=0.05, abs=0.5)
    assert st.eta_unknown == []
    text = st.format()
    assert "nodeA 4242" in text and "4/6 done, 1 running" in text and "interrupted" in text and "ETA" in text


def test_each_pair_records_its_cpu_time_and_status_sums_it(config, clean):
    """``cpu_seconds``: the pair's own CPU time (load-independent, so a set's work can be stated whatever shared the
    cores); ``bdi-ppl status`` sums it over the finished pairs, and one folder's sum is the suite line's."""
    from bdi_ppl.run_folder import suite_summary

    records = [json.loads(p.read_text()) for p in sorted((clean / "results").glob("*/seed*.json"))]
    assert len(records) == 6
    from bdi_ppl.pair import git_commit as _git_commit

    for r in records:  # single-threaded pairs: CPU time is positive and at most the wall time (plus slack)
        assert 0 < r["cpu_seconds"] <= 1.5 * r["wall_seconds"] + 0.5
        assert r["git_commit"] == _git_commit()  # each pair names the code it ran, not only the folder's first
    st = study_status(clean)
    assert st.cpu_pairs == 6 and st.cpu_seconds == pytest.approx(sum(r["cpu_seconds"] for r in records))
    assert f"CPU time of 6 finished pair(s) {st.cpu_seconds / 3600:.2f} h" in st.format()
    assert f"CPU time of 6 finished pair(s) {st.cpu_seconds / 3600:.2f} h" in suite_summary([st])
    assert st.cpu_left_seconds is None  # nothing to come


def test_status_counts_the_cpu_work_left_at_each_methods_mean(config, clean, tmp_path):
    """Pending pairs count at their method's mean CPU time; a method with no CPU record makes it a lower bound."""
    import shutil

    from bdi_ppl.run_folder import suite_summary

    out = tmp_path / "run"
    shutil.copytree(clean, out)
    cpu = {label: [json.loads(result_path(out, label, s).read_text())["cpu_seconds"] for s in (0, 1, 2)]
           for label in ("DAgger", "HG-DAgger")}
    result_path(out, "HG-DAgger", 2).unlink()
    st = study_status(out)
    assert st.cpu_left_seconds == pytest.approx(np.mean(cpu["HG-DAgger"][:2])) and st.cpu_left_unknown == []
    assert f"CPU work left {st.cpu_left_seconds / 3600:.2f} h" in st.format()
    for seed in (0, 1):  # HG-DAgger now has no finished pair, so no CPU record: DAgger's pending pair alone counts
        result_path(out, "HG-DAgger", seed).unlink()
    result_path(out, "DAgger", 0).unlink()
    st = study_status(out)
    assert st.cpu_left_seconds == pytest.approx(np.mean(cpu["DAgger"][1:])) and st.cpu_left_unknown == ["HG-DAgger"]
    assert "CPU work left at least" in st.format() and "no CPU record of HG-DAgger" in st.format()
    assert "CPU work left at least" in suite_summary([st])
    # every pair to come is of a method with no CPU record (DAgger all done, HG-DAgger pending): the work
    # left is unknown, not "at least 0.00 h", and the suite line leaves it out
    out2 = tmp_path / "run2"
    shutil.copytree(clean, out2)
    result_path(out2, "HG-DAgger", 2).unlink()
    for seed in (0, 1):  # results written before CPU records existed
        rec = json.loads(result_path(out2, "HG-DAgger", seed).read_text())
        del rec["cpu_seconds"]
        result_path(out2, "HG-DAgger", seed).write_text(json.dumps(rec))
    st = study_status(out2)
    assert st.cpu_pairs == 3 and st.cpu_left_seconds is None and st.cpu_left_unknown == ["HG-DAgger"]
    assert "CPU work left unknown (no CPU record of HG-DAgger yet)" in st.format()
    assert "at least 0.00" not in st.format() and "CPU work left" not in suite_summary([st])


def test_bad_backend_arguments_are_named(tmp_path):
    with pytest.raises(ValueError, match="backend must be one of"):
        make_backend(2, "threads")
    with pytest.raises(ValueError, match="workers must be a positive int"):
        make_backend(0)


def test_status_eta_counts_only_the_pairs_the_current_run_was_asked_for(config, clean, tmp_path):
    """A run started with ``--methods`` leaves other methods' pairs pending: they are not in its ETA."""
    import shutil

    out = tmp_path / "run"
    shutil.copytree(clean, out)
    for label, seed in [("HG-DAgger", 1), ("HG-DAgger", 2)]:
        result_path(out, label, seed).unlink()
    (out / "runner.json").write_text(json.dumps({"workers": 1, "todo": [["HG-DAgger", 1]]}))
    marker_path(out, "HG-DAgger", 1).write_text(json.dumps(
        {"label": "HG-DAgger", "seed": 1, "since": time.time(), "driver_host": os.uname().nodename,
         "driver_pid": os.getpid()}))
    st = study_status(out)
    assert st.pending == [("HG-DAgger", 2)] and st.queued == 0
    mean = np.mean([json.loads(result_path(out, lab, s).read_text())["wall_seconds"] for lab, s in st.done
                    if lab == "HG-DAgger"])
    assert st.eta_seconds == pytest.approx(mean, rel=0.05, abs=0.5)  # the running pair only
    assert "0 of them queued" in st.format()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # once that run's driver is gone, its --methods no longer say what is queued
    (out / "runner.json").write_text(json.dumps({"workers": 1, "pid": dead.pid, "todo": [["HG-DAgger", 1]]}))
    st = study_status(out)
    assert st.queued is None and "queued" not in st.format()


def test_status_eta_of_a_method_with_no_finished_pair_is_a_lower_bound(config, clean, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(clean, out)
    for seed in (0, 1, 2):
        result_path(out, "HG-DAgger", seed).unlink()
    (out / "runner.json").write_text(json.dumps({"workers": 1}))
    marker_path(out, "HG-DAgger", 0).write_text(json.dumps(
        {"label": "HG-DAgger", "seed": 0, "since": time.time(), "driver_host": os.uname().nodename,
         "driver_pid": os.getpid()}))
    st = study_status(out)
    dagger = np.mean([json.loads(result_path(out, "DAgger", s).read_text())["wall_seconds"] for s in (0, 1, 2)])
    assert st.eta_unknown == ["HG-DAgger"]
    assert st.eta_seconds == pytest.approx(3 * dagger, rel=0.05, abs=0.5)  # 2 pending + 1 running, at DAgger's mean
    assert "ETA at least" in st.format() and "no finished pair of HG-DAgger" in st.format()


def test_a_suite_shares_one_pool_and_each_study_gets_its_own_numbers(config, clean, tmp_path):
    """``bdi-ppl run A.toml B.toml --out-dir D``: every pair of both studies through one two-worker pool, each
    study in ``D/<name>``, each pair's numbers those of the study run alone."""
    from bdi_ppl.cli import main

    other = tmp_path / "tiny_b.toml"
    other.write_text(CONFIG.replace('name = "tiny"', 'name = "tiny_b"').replace("seeds = [0, 1, 2]", "seeds = [0, 1]"))
    assert main(["run", str(config), str(other), "--out-dir", str(tmp_path / "suite"), "--workers", "2"]) == 0
    a, b = tmp_path / "suite" / "tiny", tmp_path / "suite" / "tiny_b"
    _assert_same_folder(clean, a)
    pids = set()
    for folder, seeds in ((a, (0, 1, 2)), (b, (0, 1))):
        for label in ("DAgger", "HG-DAgger"):
            for s in seeds:
                r = json.loads(result_path(folder, label, s).read_text())
                assert _numbers(r) == _numbers(json.loads(result_path(clean, label, s).read_text())), (folder, s)
                pids.add(r["worker"]["pid"])
        assert json.loads((folder / "runner.json").read_text())["pairs"] == 2 * len(seeds)
        assert study_status(folder).pending == []
    assert len(pids) == 2 and os.getpid() not in pids  # one pool of two workers served both studies
    (tmp_path / "suite" / "README.md").write_text("notes beside the run folders")
    assert run_folders(tmp_path / "suite") == [a, b] and run_folders(a) == [a]  # `bdi-ppl status <out-dir>`
    with pytest.raises(FileNotFoundError, match="nor a folder of run folders"):
        run_folders(tmp_path / "suite" / "README.md")
    assert main(["figures", str(tmp_path / "suite"), "--out", str(tmp_path / "figs")]) == 0  # each folder's own
    assert {p.parent.name for p in (tmp_path / "figs").glob("*/*.png")} == {"tiny", "tiny_b"}


def test_a_suite_names_the_config_at_fault(config, tmp_path, capsys):
    from bdi_ppl.cli import main

    other = tmp_path / "tiny_c.toml"
    other.write_text(CONFIG.replace('name = "tiny"', 'name = "tiny_c"').replace("HG-DAgger", "EnsembleDAgger"))
    out = tmp_path / "suite"
    with pytest.raises(SystemExit) as e:
        main(["run", str(config), str(other), "--out-dir", str(out), "--methods", "HG-DAgger"])
    assert e.value.code == 2
    assert f"{other}: methods: 'HG-DAgger' is not in the config" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:  # the same config twice would write one folder twice
        main(["run", str(config), str(config), "--out-dir", str(out)])
    assert e.value.code == 2
    assert "two configs write the same run folder" in capsys.readouterr().err
    assert not list(out.glob("*/results/*/*.json"))


def test_plan_study_puts_the_default_folder_under_out_dir_and_execute_plans_refuses_one_folder_twice(config, tmp_path):
    """``out_dir`` is the parent of ``<name>[-quick]`` (the CLI's ``--out-dir``); ``out`` still wins. The
    library entry point refuses two plans writing one folder itself, with the CLI's message."""
    plan = study.plan_study(config, out_dir=tmp_path / "suite", quick=True)
    assert plan.folder == tmp_path / "suite" / "tiny-quick"
    assert study.plan_study(config, out=tmp_path / "x", out_dir=tmp_path / "suite").folder == tmp_path / "x"
    with pytest.raises(ValueError, match="two configs write the same run folder"):
        study.execute_plans([plan, study.plan_study(config, out_dir=tmp_path / "suite", quick=True)])
    assert not list((tmp_path / "suite").glob("*/results/*/*.json"))


def test_status_of_a_suite_sums_the_work_of_its_folders_over_the_shared_pool(config, clean, tmp_path, capsys):
    """``bdi-ppl status A B``: each folder's report, then one line over both; folders driven by one runner (a
    suite) get the pool's ETA: the work left in both over its workers."""
    import shutil

    from bdi_ppl.cli import main
    from bdi_ppl.run_folder import suite_summary

    folders = [tmp_path / "a", tmp_path / "b"]
    for k, out in enumerate(folders):
        shutil.copytree(clean, out)
        for seed in (1, 2)[: k + 1]:
            result_path(out, "HG-DAgger", seed).unlink()
        (out / "runner.json").write_text(json.dumps({"workers": 2, "pid": os.getpid()}))
    marker_path(folders[0], "HG-DAgger", 1).write_text(json.dumps(
        {"label": "HG-DAgger", "seed": 1, "since": time.time(), "driver_host": os.uname().nodename,
         "driver_pid": os.getpid()}))
    st = [study_status(f) for f in folders]
    means = [np.mean([json.loads(result_path(f, lab, s).read_text())["wall_seconds"] for lab, s in x.done
                      if lab == "HG-DAgger"]) for f, x in zip(folders, st, strict=True)]
    assert st[0].work_seconds == pytest.approx(means[0], rel=0.05, abs=0.5)  # the running pair
    assert st[1].work_seconds == pytest.approx(2 * means[1])  # two pending pairs
    line = suite_summary(st)
    assert line.startswith("all 2 folders: 9/12 done, 1 running, 0 failed, 2 pending; one pool: ETA ")
    eta_min = float(line.split("ETA ")[1].split(" min")[0])
    assert eta_min == pytest.approx((means[0] + 2 * means[1]) / 2 / 60, abs=0.06)
    (folders[1] / "runner.json").write_text(json.dumps({"workers": 2, "pid": 1}))  # another runner: no pool ETA
    assert "ETA" not in suite_summary([study_status(f) for f in folders])
    assert main(["status", str(folders[0]), str(folders[1])]) == 0
    out = capsys.readouterr().out
    assert f"{folders[0]}: 5/6 done" in out and f"{folders[1]}: 4/6 done" in out and "all 2 folders" in out
    for f in folders:  # no finished pair anywhere: no estimate at all
        for label, seed in PAIRS:
            result_path(f, label, seed).unlink(missing_ok=True)
        (f / "runner.json").write_text(json.dumps({"workers": 2, "pid": os.getpid()}))
    assert "ETA" not in suite_summary([study_status(f) for f in folders])
