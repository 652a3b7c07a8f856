"""Where a study's (method, seed) pairs run: in this process, in a local process pool, or on Ray.

Every pair is independent and seeded by its own seed, so the pairs of a study are embarrassingly
parallel. A backend runs :func:`execute_pair` and hands its *outcome* back to the driver, which alone
writes the run folder (:func:`bdi_ppl.run_folder.record_outcome`); an outcome carries the metrics and the
artifact files as bytes, so Ray workers need no shared file system. A backend is not tied to one run folder:
each submitted :data:`Job` names its own, so the pairs of several studies can share one pool
(:func:`bdi_ppl.study.execute_plans`, ``bdi-ppl run A.toml B.toml …``) and no core idles while one study's last
pairs finish.

Each pair runs single-threaded (torch intra-op threads and every BLAS/OpenMP pool limited to one), in
every backend, so a pair's numbers do not depend on the backend, the number of workers or the order.

* ``"process"`` (default for ``workers > 1``): ``concurrent.futures.ProcessPoolExecutor`` with the
  ``spawn`` start method and at most ``workers`` pairs in flight; a worker dies with its driver
  (``PR_SET_PDEATHSIG`` on Linux), so killing the driver leaves no orphans computing.
* ``"ray"``: the same pairs as Ray tasks (``num_cpus=1``) on a running cluster (``address="auto"``) or on
  a local instance of ``workers`` CPUs. Install with ``pip install 'bdi_ppl[ray]'``; every node needs
  bdi_ppl importable (the same environment).

>>> # bdi-ppl run experiments/ch3_aperture.toml --workers 2           (shell)
>>> # bdi-ppl run experiments/ch3_aperture.toml --backend ray --address auto
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

__all__ = ["BACKENDS", "Job", "execute_pair", "single_threaded", "make_backend", "run_pairs", "default_workers"]

BACKENDS = ("process", "ray")
_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS")

Pair = tuple[dict[str, Any], int]  # (run, seed)
#: one pair to run: (its run folder, the study config, the run, the seed)
Job = tuple[Path, dict[str, Any], dict[str, Any], int]
Outcome = dict[str, Any]


def default_workers() -> int:
    """The cores this process may use (its CPU affinity, else ``os.cpu_count()``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Torch (:func:`bdi_ppl.models.nets.single_thread`) and every threadpool (BLAS, OpenMP) limited to
    one thread; restored after."""
    from threadpoolctl import threadpool_limits

    from bdi_ppl.models.nets import single_thread

    with single_thread(), threadpool_limits(limits=1):
        yield


def execute_pair(cfg: dict[str, Any], run: dict[str, Any], seed: int, marker_folder: str | None = None,
                 backend: str = "inprocess") -> Outcome:
    """Run one pair (:func:`bdi_ppl.pair.run_one`) and return its outcome; never raises for the pair's errors.

    :param marker_folder: if given (a local run folder), write the pair's running marker there first.
    :returns: ``{"ok", "label", "seed", "worker", "metrics", "artifacts"}`` (artifacts: relative path →
        bytes) or, when the pair raised, ``{"ok": False, ..., "traceback"}``.
    """
    from bdi_ppl.pair import run_one
    from bdi_ppl.run_folder import mark_running

    worker = {"host": socket.gethostname(), "pid": os.getpid(), "backend": backend, "started": time.time()}
    base = {"label": run["label"], "seed": seed, "worker": worker}
    if marker_folder is not None:
        driver = os.getpid() if backend == "inprocess" else os.getppid()
        mark_running(Path(marker_folder), run["label"], seed, driver, worker_host=worker["host"],
                     worker_pid=worker["pid"], backend=backend)
    try:
        with tempfile.TemporaryDirectory(prefix="bdi_ppl_pair_") as tmp, single_threaded():
            art = Path(tmp) / "artifacts"
            metrics = run_one(cfg, run, seed, artifact_dir=art)
            files = {p.relative_to(art).as_posix(): p.read_bytes() for p in sorted(art.rglob("*")) if p.is_file()}
    except Exception:  # a pair's failure is data: recorded, and the study goes on
        worker["finished"] = time.time()
        return {**base, "ok": False, "traceback": traceback.format_exc()}
    worker["finished"] = time.time()
    return {**base, "ok": True, "metrics": metrics, "artifacts": files}


def _failed(run: dict[str, Any], seed: int, backend: str, message: str) -> Outcome:
    return {"label": run["label"], "seed": seed, "ok": False, "traceback": message,
            "worker": {"host": None, "pid": None, "backend": backend}}


class _Done:
    """The handle of a pair that already ran (in this process): its outcome (hashable by identity)."""

    __slots__ = ("outcome",)

    def __init__(self, outcome: Outcome) -> None:
        self.outcome = outcome


class InProcess:
    """Pairs one after another in this process (``workers=1``)."""

    name = "inprocess"

    def __init__(self) -> None:
        self.capacity = 1

    def submit(self, folder: Path, cfg: dict[str, Any], run: dict[str, Any], seed: int) -> _Done:
        return _Done(execute_pair(cfg, run, seed, str(folder), self.name))

    def wait(self, handles: Iterable[_Done]) -> list[tuple[_Done, Outcome]]:
        return [(h, h.outcome) for h in handles]

    def close(self, cancel: bool = False) -> None:
        pass


def _init_worker() -> None:
    """Process-pool worker start: ignore Ctrl-C (the driver handles it) and die with the driver."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        if os.getppid() == 1:  # the driver died before prctl took effect
            os._exit(1)


class ProcessPool:
    """A local pool of ``workers`` spawned processes, each single-threaded."""

    name = "process"

    def __init__(self, workers: int) -> None:
        import multiprocessing as mp

        self.capacity = workers
        self._mp = mp.get_context("spawn")
        self._pool = self._new_pool()
        self._pairs: dict[Future, Pair] = {}

    def _new_pool(self) -> ProcessPoolExecutor:
        with _child_env():
            return ProcessPoolExecutor(max_workers=self.capacity, mp_context=self._mp, initializer=_init_worker)

    def submit(self, folder: Path, cfg: dict[str, Any], run: dict[str, Any], seed: int) -> Future:
        with _child_env():  # workers are spawned lazily, on submit
            fut = self._pool.submit(execute_pair, cfg, run, seed, str(folder), self.name)
        self._pairs[fut] = (run, seed)
        return fut

    def wait(self, handles: Iterable[Future]) -> list[tuple[Future, Outcome]]:
        done, _ = wait(list(handles), return_when=FIRST_COMPLETED)
        out = []
        broken = False
        for fut in done:
            run, seed = self._pairs.pop(fut)
            try:
                out.append((fut, fut.result()))
            except BrokenProcessPool as e:  # a worker died (killed, out of memory, a crash in C)
                broken = True
                out.append((fut, _failed(run, seed, self.name, f"worker process died: {e!r}")))
        if broken:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
        return out

    def close(self, cancel: bool = False) -> None:
        if cancel:
            for proc in list(getattr(self._pool, "_processes", {}).values()):
                with contextlib.suppress(Exception):
                    proc.kill()
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)


class Ray:
    """Pairs as Ray tasks on a cluster (``address``) or on a local instance of ``workers`` CPUs."""

    name = "ray"

    def __init__(self, workers: int | None, address: str | None) -> None:
        try:
            import ray
        except ImportError as e:
            raise ValueError("backend 'ray' needs Ray: pip install 'bdi_ppl[ray]'") from e
        self._ray = ray
        self._owns = not ray.is_initialized()
        if self._owns:
            kw: dict[str, Any] = {"address": address} if address else {"num_cpus": workers}
            ray.init(include_dashboard=False, log_to_driver=False, **kw)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.capacity = min(cpus, workers) if workers and address else cpus
        self._task = ray.remote(num_cpus=1, max_retries=0)(execute_pair)
        self._pairs: dict[Any, Pair] = {}

    def submit(self, folder: Path, cfg: dict[str, Any], run: dict[str, Any], seed: int) -> Any:
        from bdi_ppl.run_folder import mark_running

        mark_running(folder, run["label"], seed, os.getpid(), backend=self.name)
        ref = self._task.remote(cfg, run, seed, None, self.name)
        self._pairs[ref] = (run, seed)
        return ref

    def wait(self, handles: Iterable[Any]) -> list[tuple[Any, Outcome]]:
        ready, _ = self._ray.wait(list(handles), num_returns=1)
        out = []
        for ref in ready:
            run, seed = self._pairs.pop(ref)
            try:
                out.append((ref, self._ray.get(ref)))
            except self._ray.exceptions.RayError as e:  # the task's worker died or was lost
                out.append((ref, _failed(run, seed, self.name, f"ray task failed: {e!r}")))
        return out

    def close(self, cancel: bool = False) -> None:
        if cancel:
            for ref in list(self._pairs):
                with contextlib.suppress(Exception):
                    self._ray.cancel(ref, force=True)
        if self._owns:
            self._ray.shutdown()


@contextlib.contextmanager
def _child_env() -> Iterator[None]:
    """Processes started inside inherit one-thread BLAS/OpenMP settings (read when they load)."""
    old = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: "1" for k in _THREAD_VARS})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def make_backend(workers: int, backend: str = "process", address: str | None = None) -> Any:
    """The backend for ``workers`` and ``backend`` (``workers == 1`` with ``"process"``: in this process)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}; got {backend!r}")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive int; got {workers!r}")
    if backend == "ray":
        return Ray(workers, address)
    return InProcess() if workers == 1 else ProcessPool(workers)


def run_pairs(backend: Any, jobs: list[Job], on_outcome: Callable[[Job, Outcome], None]) -> None:
    """Run ``jobs`` (in order; they may belong to several run folders) on ``backend`` with at most
    ``backend.capacity`` pairs in flight, calling ``on_outcome(job, outcome)`` in the driver as each finishes.
    On Ctrl-C the running pairs are cancelled (their results are lost; finished ones were already recorded)
    and ``KeyboardInterrupt`` propagates."""
    queue = list(jobs)
    inflight: dict[Any, Job] = {}
    try:
        while queue or inflight:
            while queue and len(inflight) < backend.capacity:
                job = queue.pop(0)
                inflight[backend.submit(*job)] = job
            for handle, outcome in backend.wait(list(inflight)):
                on_outcome(inflight.pop(handle), outcome)
    except BaseException:
        backend.close(cancel=True)
        raise
    backend.close()
