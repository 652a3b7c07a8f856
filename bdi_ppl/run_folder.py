"""The run folder on disk: where each (method, seed) pair's result, failure and running marker live.

Only the study's driver process writes here (workers return their outcome to it), and every write is
atomic, so a folder is consistent whenever the driver is killed::

    config.json  meta.json  runner.json  summary.md
    results/<label>/seed<k>.json          finished: the pair's metrics (written last)
    results/<label>/seed<k>/              its artifact arrays (complete whenever the .json exists)
    results/<label>/seed<k>.failed.json   failed: where, when, and the traceback
    results/<label>/seed<k>.running.json  running: by whom (host, pid) and since when

:func:`study_status` reads a folder back (``bdi-ppl status RUN_FOLDER``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["result_path", "failed_path", "marker_path", "run_folders", "read_json", "read_run_config", "read_result",
           "check_artifacts", "check_run_folder", "write_json", "record_outcome", "mark_running",
           "clear_marker", "study_status", "suite_summary", "StudyStatus"]


def _slug(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", label)


def result_path(folder: Path, label: str, seed: int) -> Path:
    """``results/<label>/seed<k>.json``; its artifact folder is ``result_path(...).with_suffix("")``."""
    return Path(folder) / "results" / _slug(label) / f"seed{seed}.json"


def failed_path(folder: Path, label: str, seed: int) -> Path:
    return result_path(folder, label, seed).with_suffix(".failed.json")


def marker_path(folder: Path, label: str, seed: int) -> Path:
    return result_path(folder, label, seed).with_suffix(".running.json")


def read_json(path: str | Path, what: str, *, table: bool = True) -> Any:
    """The JSON in ``path`` (with ``table``: a JSON object, as every file of a run folder holds); a file of
    another kind raises a ``ValueError`` that names it and says it is not ``what``."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not {what}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path} is not {what}: not a JSON file ({e})") from None
    if table and not isinstance(data, dict):
        raise ValueError(f"{path} is not {what}: it holds a JSON {type(data).__name__}, not an object")
    return data


def _run_config_problem(cfg: dict[str, Any]) -> str | None:
    """What is missing from a run folder's ``config.json`` for the readers (status, figures, resume), or None."""
    for key, kind in (("name", str), ("loop", str), ("task", str), ("seeds", list), ("runs", list)):
        if not isinstance(cfg.get(key), kind):
            return f"its {key!r} is missing or not a {'list' if kind is list else 'string'}"
    if not all(isinstance(s, int) and not isinstance(s, bool) for s in cfg["seeds"]):
        return f"its 'seeds' must be integers; got {cfg['seeds']!r}"
    for run in cfg["runs"]:
        if not (isinstance(run, dict) and isinstance(run.get("label"), str) and isinstance(run.get("method"), str)):
            return f"each of its 'runs' must be an object with a 'label' and a 'method'; got {run!r}"
    return None


def read_run_config(folder: str | Path) -> dict[str, Any]:
    """A run folder's ``config.json``, checked for what its readers use; ``FileNotFoundError`` if there is none,
    ``ValueError`` naming the file if it is not a run folder's config."""
    path = Path(folder) / "config.json"
    if not path.exists():
        raise FileNotFoundError(f"{folder} is not a run folder (no config.json)")
    cfg = read_json(path, "a run folder's config.json")
    problem = _run_config_problem(cfg)
    if problem is not None:
        raise ValueError(f"{path} is not a run folder's config.json: {problem}")
    return cfg


def read_result(path: str | Path) -> dict[str, Any]:
    """A finished pair's ``seed<k>.json`` (a JSON object with its ``label`` and ``seed``)."""
    record = read_json(path, "a pair's result (seed<k>.json)")
    if not isinstance(record.get("label"), str) or not isinstance(record.get("seed"), int):
        raise ValueError(f"{path} is not a pair's result (seed<k>.json): it has no 'label' and 'seed'")
    return record


def check_artifacts(folder: str | Path) -> None:
    """Every array file of the finished pairs of run folder ``folder`` is of its kind (``.npz``: a zip archive,
    ``.npy``: a NumPy array file), so that the figures can read them; else a ``ValueError`` naming the file."""
    import zipfile

    for path in sorted((Path(folder) / "results").glob("*/seed*/**/*.np[yz]")):
        if path.suffix == ".npz" and not zipfile.is_zipfile(path):
            raise ValueError(f"{path} is not an .npz array archive")
        if path.suffix == ".npy":
            with path.open("rb") as fh:
                if fh.read(6) != b"\x93NUMPY":
                    raise ValueError(f"{path} is not a .npy array file")


def check_run_folder(folder: str | Path) -> dict[str, Any]:
    """Check that ``folder`` is a run folder whose files are of their kinds (``config.json``, each finished pair's
    result, its array files), as ``bdi-ppl figures`` reads them; returns the config. A file of the wrong kind or
    shape raises a ``ValueError`` naming it (``FileNotFoundError``: no ``config.json``)."""
    cfg = read_run_config(folder)
    for run in cfg["runs"]:
        for seed in cfg["seeds"]:
            path = result_path(Path(folder), run["label"], seed)
            if path.exists():
                read_result(path)
    check_artifacts(folder)
    return cfg


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as JSON atomically: the file is either complete or absent."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=float))
    os.replace(tmp, path)


def mark_running(folder: Path, label: str, seed: int, driver_pid: int, **who: Any) -> None:
    """Record that a pair has started: the study driver's pid (the pair runs while it lives), ``who``
    (``worker_host``, ``worker_pid``, ``backend``) and the time."""
    write_json(marker_path(folder, label, seed), {"label": label, "seed": seed, "since": time.time(),
                                                  "driver_host": socket.gethostname(), "driver_pid": driver_pid,
                                                  **who})


def clear_marker(folder: Path, label: str, seed: int) -> None:
    marker_path(folder, label, seed).unlink(missing_ok=True)


def record_outcome(folder: Path, outcome: dict[str, Any]) -> None:
    """Write one pair's outcome (from :func:`bdi_ppl.executors.execute_pair`) into the folder.

    A success writes the artifact files into a fresh folder, renames it into place, then writes the
    metrics JSON, so the JSON's presence means the pair is complete. A failure writes ``.failed.json``.
    """
    label, seed = outcome["label"], outcome["seed"]
    path = result_path(folder, label, seed)
    if outcome["ok"]:
        art = path.with_suffix("")
        staging = art.with_name(f".{art.name}.partial")
        shutil.rmtree(staging, ignore_errors=True)
        for rel, data in outcome["artifacts"].items():
            target = staging / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        staging.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(art, ignore_errors=True)  # a previous, interrupted attempt's arrays
        os.replace(staging, art)
        write_json(path, {**outcome["metrics"], "worker": outcome["worker"]})
        failed_path(folder, label, seed).unlink(missing_ok=True)
    else:
        write_json(failed_path(folder, label, seed),
                   {"label": label, "seed": seed, "worker": outcome["worker"], "traceback": outcome["traceback"]})
    clear_marker(folder, label, seed)


def _alive(host: str | None, pid: int | None) -> bool | None:
    """Whether process ``pid`` on ``host`` is alive (``None``: cannot tell from this host)."""
    if host != socket.gethostname() or pid is None:
        return None
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass
class StudyStatus:
    """Which pairs of a run folder are done, running, failed or pending, and an ETA."""

    folder: Path
    done: list[tuple[str, int]] = field(default_factory=list)
    running: list[dict[str, Any]] = field(default_factory=list)
    failed: list[dict[str, Any]] = field(default_factory=list)
    pending: list[tuple[str, int]] = field(default_factory=list)
    interrupted: list[tuple[str, int]] = field(default_factory=list)  # marker left by a runner that is gone
    mean_pair_seconds: float | None = None
    workers: int | None = None
    eta_seconds: float | None = None
    eta_unknown: list[str] = field(default_factory=list)  # methods with pairs to come but none finished yet
    queued: int | None = None  # pending pairs the current runner was asked for (``None``: unknown, all)
    work_seconds: float | None = None  # the work left (one worker's seconds); eta_seconds = work / workers
    runner_pid: int | None = None  # the driver of the current run (a suite's folders share one)
    cpu_seconds: float = 0.0  # CPU time of the finished pairs that record it (``cpu_seconds``; load-independent)
    cpu_pairs: int = 0  # how many finished pairs record it (results written before it existed do not)
    cpu_left_seconds: float | None = None  # pending and running pairs, each at its method's mean CPU time
    cpu_left_unknown: list[str] = field(default_factory=list)  # methods with pairs to come but no CPU record yet

    @property
    def total(self) -> int:
        return len(self.done) + len(self.running) + len(self.failed) + len(self.pending)

    def format(self) -> str:
        """A report a person can read (what ``bdi-ppl status`` prints)."""
        now = time.time()
        lines = [f"{self.folder}: {len(self.done)}/{self.total} done, {len(self.running)} running, "
                 f"{len(self.failed)} failed, {len(self.pending)} pending"
                 + (f" ({self.queued} of them queued in the current run)"
                    if self.queued is not None and self.queued != len(self.pending) else "")]
        for r in self.running:
            who = r.get("worker_host", r.get("driver_host", "?"))
            pid = r.get("worker_pid", r.get("backend", ""))
            lines.append(f"  running  {r['label']} seed {r['seed']}: {who} {pid}, "
                         f"since {time.strftime('%H:%M:%S', time.localtime(r['since']))} "
                         f"({(now - r['since']) / 60:.1f} min)")
        for f in self.failed:
            last = f["traceback"].strip().splitlines()[-1] if f["traceback"].strip() else "?"
            lines.append(f"  failed   {f['label']} seed {f['seed']}: {last} "
                         f"(traceback in {failed_path(self.folder, f['label'], f['seed'])})")
        for label, seed in self.interrupted:
            lines.append(f"  pending  {label} seed {seed}: its runner is gone (interrupted); a rerun redoes it")
        if self.mean_pair_seconds is not None:
            lines.append(f"  mean pair time {self.mean_pair_seconds:.0f} s")
        if self.cpu_pairs:
            lines.append(f"  CPU time of {self.cpu_pairs} finished pair(s) {self.cpu_seconds / 3600:.2f} h "
                         f"(mean {self.cpu_seconds / self.cpu_pairs:.0f} s)")
        if self.cpu_left_seconds is None and self.cpu_left_unknown:
            lines.append(f"  CPU work left unknown (no CPU record of {', '.join(self.cpu_left_unknown)} yet)")
        elif self.cpu_left_seconds is not None:
            lines.append(f"  CPU work left {'at least ' if self.cpu_left_unknown else ''}"
                         f"{self.cpu_left_seconds / 3600:.2f} h, each pair to come at its method's mean"
                         + (f" (no CPU record of {', '.join(self.cpu_left_unknown)} yet)"
                            if self.cpu_left_unknown else ""))
        if self.eta_seconds is not None:
            lines.append(f"  ETA {'at least ' if self.eta_unknown else ''}{self.eta_seconds / 60:.1f} min with "
                         f"{self.workers} worker(s)" + (f" (no finished pair of {', '.join(self.eta_unknown)} yet; "
                                                        "counted at the shortest method's mean)"
                                                        if self.eta_unknown else ""))
        return "\n".join(lines)


def run_folders(path: str | Path) -> list[Path]:
    """``path`` itself if it is a run folder (it holds ``config.json``), else the run folders directly in it, sorted
    (a suite's ``--out-dir``: ``bdi-ppl status studies/robot_suite``); neither: ``FileNotFoundError``."""
    path = Path(path)
    if (path / "config.json").exists():
        return [path]
    inside = sorted(p for p in path.iterdir() if (p / "config.json").exists()) if path.is_dir() else []
    if not inside:
        raise FileNotFoundError(f"{path} is not a run folder (no config.json) nor a folder of run folders")
    return inside


def study_status(folder: str | Path) -> StudyStatus:
    """Read a run folder's state (see the module docstring). ETA: the work left (pending pairs, plus what
    is left of running ones), each at the mean finished pair time of its method (methods differ by orders
    of magnitude; a method with none finished counts at the smallest method mean, and the ETA says it is a
    lower bound), over the runner's worker count."""
    folder = Path(folder)
    cfg = read_run_config(folder)
    runner_path = folder / "runner.json"
    runner = read_json(runner_path, "a run folder's runner.json") if runner_path.exists() else {}
    st = StudyStatus(folder=folder, workers=runner.get("workers"), runner_pid=runner.get("pid"))
    by_method: dict[str, list[float]] = {}
    cpu_by_method: dict[str, list[float]] = {}
    method_of = {run["label"]: run.get("method", run["label"]) for run in cfg["runs"]}
    for run in cfg["runs"]:
        for seed in cfg["seeds"]:
            label = run["label"]
            res, fail, mark = (result_path(folder, label, seed), failed_path(folder, label, seed),
                               marker_path(folder, label, seed))
            if res.exists():
                st.done.append((label, seed))
                record = read_result(res)
                sec, cpu = record.get("wall_seconds"), record.get("cpu_seconds")
                if isinstance(sec, (int, float)):
                    by_method.setdefault(method_of[label], []).append(float(sec))
                if isinstance(cpu, (int, float)):
                    cpu_by_method.setdefault(method_of[label], []).append(float(cpu))
            elif mark.exists() and _alive(*_who(marker := _marker(mark))) is not False:
                st.running.append(marker)
            elif fail.exists():
                st.failed.append(_failure(fail))
            else:
                st.pending.append((label, seed))
                if mark.exists():
                    st.interrupted.append((label, seed))
    over = runner.get("pid") is not None and _alive(socket.gethostname(), runner["pid"]) is False
    if "todo" in runner and not over:  # a run started with --methods/--seeds: only its own pairs are still to come
        asked = {(label, int(seed)) for label, seed in runner["todo"]}
        st.queued = sum(1 for pair in st.pending if pair in asked)
    _cpu_work(st, cpu_by_method, method_of)
    seconds = [sec for secs in by_method.values() for sec in secs]
    if seconds:
        st.mean_pair_seconds = float(sum(seconds) / len(seconds))
        now = time.time()
        means = {m: sum(v) / len(v) for m, v in by_method.items()}
        floor = min(means.values())

        def mean_of(label: str) -> float:
            method = method_of.get(label, label)
            if method not in means and method not in st.eta_unknown:
                st.eta_unknown.append(method)
            return means.get(method, floor)

        waiting = [pair for pair in st.pending if st.queued is None or pair in asked]
        st.work_seconds = sum(mean_of(label) for label, _ in waiting) + sum(
            max(0.0, mean_of(r["label"]) - (now - r["since"])) for r in st.running)
        if st.running and st.workers:
            st.eta_seconds = st.work_seconds / st.workers
    return st


def _cpu_work(st: StudyStatus, cpu_by_method: dict[str, list[float]], method_of: dict[str, str]) -> None:
    """The folder's CPU work: done (the finished pairs' recorded CPU time) and to come (every pending or running
    pair at its method's mean CPU time, whatever the current run was asked for): what the 6-hour kind of budget is
    checked against on a shared machine."""
    st.cpu_seconds = sum(sum(v) for v in cpu_by_method.values())
    st.cpu_pairs = sum(len(v) for v in cpu_by_method.values())
    to_come = [label for label, _ in st.pending] + [r["label"] for r in st.running]
    if not to_come or not cpu_by_method:
        return
    means = {m: sum(v) / len(v) for m, v in cpu_by_method.items()}
    known = []
    for label in to_come:
        method = method_of.get(label, label)
        if method in means:
            known.append(means[method])
        elif method not in st.cpu_left_unknown:
            st.cpu_left_unknown.append(method)
    # no pair to come has a CPU record: the work left is unknown, not "at least 0 h"
    st.cpu_left_seconds = float(sum(known)) if known else None


def suite_summary(statuses: list[StudyStatus]) -> str:
    """One line over several run folders (``bdi-ppl status A B …``): the pairs of all of them and, when one
    runner drives them all (a suite, ``bdi-ppl run A.toml B.toml …``: one pool), the ETA of the pool: the work
    left in every folder over the pool's workers. A folder with no finished pair yet has no estimate of its work,
    so the ETA is then a lower bound, and says so. Last, the CPU time of the finished pairs that record it, and
    the CPU work left in the folders (a lower bound where a method has no CPU record yet)."""
    cpu_pairs = sum(s.cpu_pairs for s in statuses)  # the set's measured work, e.g. against a time budget
    line = _pool_line(statuses) + (f"; CPU time of {cpu_pairs} finished pair(s) "
                                   f"{sum(s.cpu_seconds for s in statuses) / 3600:.2f} h" if cpu_pairs else "")
    left = [s for s in statuses if s.pending or s.running]
    if left and any(s.cpu_left_seconds is not None for s in left):
        partial = any(s.cpu_left_seconds is None or s.cpu_left_unknown for s in left)
        line += (f", CPU work left {'at least ' if partial else ''}"
                 f"{sum(s.cpu_left_seconds or 0.0 for s in left) / 3600:.2f} h")
    return line


def _pool_line(statuses: list[StudyStatus]) -> str:
    """The counts over the folders, and the shared pool's ETA (:func:`suite_summary`)."""
    done, total = sum(len(s.done) for s in statuses), sum(s.total for s in statuses)
    line = (f"all {len(statuses)} folders: {done}/{total} done, {sum(len(s.running) for s in statuses)} running, "
            f"{sum(len(s.failed) for s in statuses)} failed, {sum(len(s.pending) for s in statuses)} pending")
    pids, workers = {s.runner_pid for s in statuses}, {s.workers for s in statuses}
    if len(pids) == 1 and None not in pids and len(workers) == 1 and None not in workers and \
            any(s.running for s in statuses):
        known = [s.work_seconds for s in statuses if s.work_seconds is not None]
        unknown = [s for s in statuses if s.work_seconds is None and (s.pending or s.running)]
        partial = unknown or any(s.eta_unknown for s in statuses)
        if not known:  # no finished pair anywhere: nothing to estimate from
            return line
        line += (f"; one pool: ETA {'at least ' if partial else ''}{sum(known) / workers.pop() / 60:.1f} min"
                 + (f" (no finished pair yet in {', '.join(str(s.folder) for s in unknown)})" if unknown else ""))
    return line


def _marker(path: Path) -> dict[str, Any]:
    """A running pair's ``seed<k>.running.json`` (its ``label``, ``seed`` and start time ``since``)."""
    record = read_json(path, "a running pair's marker (seed<k>.running.json)")
    if not isinstance(record.get("since"), (int, float)) or "label" not in record or "seed" not in record:
        raise ValueError(f"{path} is not a running pair's marker: it has no 'label', 'seed' and 'since'")
    return record


def _failure(path: Path) -> dict[str, Any]:
    """A failed pair's ``seed<k>.failed.json`` (its ``label``, ``seed`` and ``traceback``)."""
    record = read_json(path, "a failed pair's record (seed<k>.failed.json)")
    if not isinstance(record.get("traceback"), str) or "label" not in record or "seed" not in record:
        raise ValueError(f"{path} is not a failed pair's record: it has no 'label', 'seed' and 'traceback'")
    return record


def _who(marker: dict[str, Any]) -> tuple[str | None, int | None]:
    """The process whose death means the pair is no longer running: the driver (it owns the workers)."""
    return marker.get("driver_host"), marker.get("driver_pid")
