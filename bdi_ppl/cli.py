"""``bdi-ppl``: the command line (demo, run, status, figures, bench, diagnose, sbc, teleop, replay).

A user error (a missing config or run folder, malformed TOML, an unknown method, key or seed) prints one
line, ``bdi-ppl: error: ...``, and exits with status 2, as argparse does; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import signal
import sys
from collections.abc import Sequence

os.environ.setdefault("MUJOCO_GL", "egl")

if sys.version_info >= (3, 11):
    from tomllib import TOMLDecodeError
else:  # pragma: no cover
    from tomli import TOMLDecodeError


class UserError(Exception):
    """Raised for bad input; printed as one line with exit status 2."""


USER_ERRORS = (ValueError, TypeError, FileNotFoundError, NotADirectoryError, TOMLDecodeError)


#: the status of a run stopped by Ctrl-C or SIGTERM (128 + SIGINT), its finished pairs kept
INTERRUPTED = 130


def _user_errors(fn, *args, **kwargs):
    """Call ``fn``; its bad-input exceptions become :class:`UserError` (only for set-up steps that run
    no study code, so a bug inside a study is never mistaken for a user's mistake)."""
    try:
        return fn(*args, **kwargs)
    except USER_ERRORS as e:
        raise UserError(str(e) if not isinstance(e, TOMLDecodeError) else f"malformed TOML: {e}") from e


def _demo(args: argparse.Namespace) -> int:
    from bdi_ppl.demo import run_demo

    run_demo(out=args.out, seed=args.seed, quick=not args.full)
    return 0


def _run(args: argparse.Namespace) -> int:
    from bdi_ppl.executors import default_workers
    from bdi_ppl.study import check_distinct_folders, create_run_folder, execute_plans, prepare_study, summarise

    workers = default_workers() if args.workers is None else args.workers
    if workers < 1:
        raise UserError(f"--workers must be at least 1; got {workers}")
    if args.backend == "ray" and importlib.util.find_spec("ray") is None:
        raise UserError("--backend ray needs Ray: pip install 'bdi_ppl[ray]'")
    if args.out is not None and (len(args.config) > 1 or args.out_dir is not None):
        raise UserError("--out names one run folder: give one config, or --out-dir for several")
    plans = []
    for config in args.config:  # every config and every value checked before any folder is created
        try:  # --out-dir DIR: DIR/<config name>, as the default runs/<config name>
            plans.append(_user_errors(prepare_study, config, out=args.out, out_dir=args.out_dir or "runs",
                                      methods=args.methods, seeds=args.seeds, quick=args.quick,
                                      overrides=args.set))
        except UserError as e:
            if len(args.config) == 1:
                raise
            raise UserError(f"{config}: {e}") from e
    _user_errors(check_distinct_folders, plans)
    for plan in plans:
        create_run_folder(plan)
    where = f"{'cluster ' + args.address if args.address else str(workers) + ' worker(s)'}"
    for plan in plans:
        print(f"{plan.folder}: {len(plan.todo)} pair(s) to run, {args.backend} backend, {where}"
              + (" (one pool for all the configs)" if len(plans) > 1 else ""), file=sys.stderr)
    signal.signal(signal.SIGTERM, _interrupt)  # `kill` is handled like Ctrl-C: finished pairs kept, markers cleared
    try:
        failures = execute_plans(plans, workers=workers, backend=args.backend, address=args.address)
    except KeyboardInterrupt:
        folders = ", ".join(str(p.folder) for p in plans)
        print(f"bdi-ppl: interrupted; finished pairs are kept in {folders}, rerun to resume", file=sys.stderr)
        return INTERRUPTED
    for plan, failed in zip(plans, failures, strict=True):
        summarise(plan, failed)
        if failed:
            print(f"bdi-ppl: {len(failed)} pair(s) failed; `bdi-ppl status {plan.folder}` shows their tracebacks",
                  file=sys.stderr)
    return 1 if any(failures) else 0


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _status(args: argparse.Namespace) -> int:
    from bdi_ppl.run_folder import run_folders, study_status, suite_summary

    folders = [f for arg in args.run_folder for f in _user_errors(run_folders, arg)]
    statuses = [_user_errors(study_status, folder) for folder in folders]
    print("\n".join(s.format() for s in statuses))
    if len(statuses) > 1:
        print(suite_summary(statuses))
    return 0


def _repo_root() -> str:
    from pathlib import Path

    return str(Path(__file__).resolve().parent.parent)


def _figures(args: argparse.Namespace) -> int:
    from pathlib import Path

    from bdi_ppl.run_folder import check_run_folder, run_folders

    folders = _user_errors(run_folders, args.run_folder)
    for folder in folders:  # every file the figures read is of its kind before any figure is drawn
        _user_errors(check_run_folder, folder)
    if _repo_root() not in sys.path:  # paper_figures/ sits beside the package in the repository
        sys.path.insert(0, _repo_root())
    from paper_figures import draw_all  # type: ignore[import-not-found]

    for folder in folders:  # a suite's --out-dir: each run folder's figures in <out>/<folder name>
        out = args.out if args.out is None or len(folders) == 1 else Path(args.out) / folder.name
        for path in draw_all(folder, out=out):
            print(path)
    return 0


def _bench(args: argparse.Namespace) -> int:
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "benchmarks" / f"{args.name}.py"
    if not script.exists():
        raise UserError(f"bench: no benchmark named {args.name!r} (looked for {script})")
    sys.argv = [str(script), *args.rest]
    runpy.run_path(str(script), run_name="__main__")
    return 0


def _diagnose(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from bdi_ppl.mhgp.diagnostics.compare import compare_vi_nuts, two_branch_data, two_branch_groups, write_report
    from bdi_ppl.models import MHGP

    if args.data:
        if args.groups:
            raise UserError("--groups labels the toy data; put the groups of --data in its npz as groups [N]")
        S, A, groups = _user_errors(_diagnose_data, args.data)
    else:
        S, A = two_branch_data(args.n, seed=args.seed)
        groups = _user_errors(two_branch_groups, args.n, args.groups) if args.groups else None
    S = S.reshape(S.shape[0], -1)
    if len(args.points) % S.shape[1]:
        raise UserError(f"--points must hold P states of Q = {S.shape[1]} coordinates each (flattened [P, Q]); "
                        f"got {len(args.points)} number(s)")
    points = np.asarray(args.points, dtype=np.float64).reshape(-1, S.shape[1])
    t0 = time.perf_counter()
    model = _user_errors(MHGP(num_components=args.components, seed=args.seed).fit, S, A, groups=groups)
    fit_s = time.perf_counter() - t0
    cmp = _user_errors(compare_vi_nuts, model, points, num_samples=args.samples, warmup_steps=args.warmup,
                       num_chains=args.chains, seed=args.seed, hyper_priors=args.hyper_priors,
                       disable_progbar=args.no_progress)
    path = write_report(cmp, args.out)
    print(f"VI fit {fit_s:.1f} s, NUTS {cmp.nuts_seconds:.1f} s, total {time.perf_counter() - t0:.1f} s",
          file=sys.stderr)
    print(path)
    return 0


def _diagnose_data(path: str):
    """``diagnose --data``: the numeric arrays S [N, ...], A [N, D] and optionally groups [N] of an .npz archive,
    read without pickle."""
    from bdi_ppl.data import load_npz

    z = load_npz(path, name="--data", required=("S", "A"), optional=("groups",))
    S, A, groups = z["S"], z["A"], z.get("groups")
    for key, arr in (("S", S), ("A", A), ("groups", groups)):
        if arr is not None and arr.dtype.kind not in "biuf":
            raise ValueError(f"--data {path}: array {key} must be numeric; got dtype {arr.dtype}")
    if S.ndim < 1 or S.shape[0] < 1:
        raise ValueError(f"--data {path}: S must be [N, Q] with N >= 1; got shape {S.shape}")
    return S, A, groups  # their shapes are checked by MHGP.fit (A [N, D] or [N], groups [N])


def _teleop(args: argparse.Namespace) -> int:
    from bdi_ppl.config import parse_overrides

    if importlib.util.find_spec("pygame") is None or importlib.util.find_spec("minari") is None:
        raise UserError("teleop needs pygame and minari: pip install 'bdi_ppl[teleop]'")
    from bdi_ppl.teleop.window import DisplayUnavailable, check_display

    try:
        check_display()  # first: without a display nothing else is worth doing
    except DisplayUnavailable as e:
        raise UserError(str(e)) from e
    from bdi_ppl.teleop.inputs import DeviceUnavailable
    from bdi_ppl.teleop.session import SessionStopped, run_teleop, teleop_tasks

    names = teleop_tasks()
    if args.task not in names:
        raise UserError(f"--task must be a 2-D or UR5e task, one of {names}; got {args.task!r}")
    if args.render_every < 1:
        raise UserError(f"--render-every must be at least 1; got {args.render_every}")
    sets = _user_errors(parse_overrides, args.set)
    bad = sorted(set(sets) - {"loop_config", "hyperparameters"})
    if bad:
        raise UserError(f"--set: unknown section(s) {bad}; use loop_config.KEY=VALUE or hyperparameters.KEY=VALUE")
    signal.signal(signal.SIGTERM, _interrupt)  # `kill`: the episode so far is saved, as with Ctrl-C
    try:
        method = args.method or {"onpolicy": "DP-OnIL_UCB", "disturbance": "MHGP-BDI"}[args.loop]
        outcome = run_teleop(args.task, args.loop, method, args.out, demonstrator=args.demonstrator,
                             input_kind=args.input, practice=args.practice, seed=args.seed, fps=args.fps,
                             require_y=not args.no_y, idle_timeout_s=args.idle_timeout,
                             loop_options=sets.get("loop_config"), hyperparameters=sets.get("hyperparameters"),
                             export_minari=not args.no_minari, viewer=args.viewer, render_every=args.render_every,
                             shadows=args.shadows)
    except (DisplayUnavailable, DeviceUnavailable, ValueError, TypeError) as e:
        raise UserError(str(e)) from e
    except SessionStopped as e:
        print(f"bdi-ppl: {e}", file=sys.stderr)
        return 1
    print(outcome.recording)
    if outcome.minari is not None:
        print(outcome.minari)
    return 0


def _replay(args: argparse.Namespace) -> int:
    from bdi_ppl.teleop.replay import draw_recording, episode_table, load_recording

    demos = _user_errors(load_recording, args.file)
    print(episode_table(demos))
    print(_user_errors(draw_recording, demos, args.out or _replay_default(args.file)))
    return 0


def _replay_default(file: str) -> str:
    from pathlib import Path

    p = Path(file)
    return str(p.with_suffix(".png")) if p.suffix == ".npz" else str(p.resolve().parent / f"{p.name}.png")


def _sbc(args: argparse.Namespace) -> int:
    from bdi_ppl.mhgp.diagnostics.sbc import SBCConfig, run_sbc, write_report

    cfg = _user_errors(SBCConfig, n=args.n, components=args.components, draws=args.draws, bins=args.bins,
                       beta=args.beta, points=tuple(args.points), seed=args.seed)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        run = _user_errors(run_sbc, cfg, args.replications, args.out, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"bdi-ppl: interrupted; finished replications are kept in {args.out}, rerun to resume", file=sys.stderr)
        return INTERRUPTED
    checks = write_report(run, figure=args.figure)
    print((run.folder / "sbc_table.md").read_text())
    print(f"{len(checks)} quantities, {len(run.records)} replications: {run.folder}", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from bdi_ppl.executors import BACKENDS  # light: no torch at import

    p = argparse.ArgumentParser(prog="bdi-ppl", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show the traceback of a user error")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="roll out the experts and the quick studies; print what was found")
    d.add_argument("--out", default="runs/demo", help="output folder (default: runs/demo)")
    d.add_argument("--seed", type=int, default=0, help="root seed (default: 0)")
    d.add_argument("--full", action="store_true", help="larger episode counts (slower)")
    d.set_defaults(func=_demo)

    r = sub.add_parser("run", help="run study configs (TOML) into run folders; resumes if interrupted")
    r.add_argument("config", nargs="+",
                   help="a study config: a TOML path, or the name of a thesis study shipped with the package "
                        "(e.g. ch4_wall_complex_kappa; bdi_ppl.resources.study_names() lists them); several run as one "
                        "suite through one worker pool, each into its own folder")
    r.add_argument("--out", default=None, help="run folder of a single config (default: runs/<config name>)")
    r.add_argument("--out-dir", default=None, help="parent of the run folders: DIR/<config name> for each config")
    r.add_argument("--methods", nargs="+", default=None, help="subset of the config's methods (of every config)")
    r.add_argument("--seeds", type=int, nargs="+", default=None, help="subset of the config's seeds (of every config)")
    r.add_argument("--quick", action="store_true", help="use the config's [quick] overrides")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value (TOML literal), e.g. --set loop_config.test_episodes=20")
    r.add_argument("--workers", type=int, default=None,
                   help="pairs run at once, each single-threaded (default: this machine's cores; 1: in-process)")
    r.add_argument("--backend", choices=BACKENDS, default="process",
                   help="process: a local process pool; ray: Ray tasks (pip install 'bdi_ppl[ray]')")
    r.add_argument("--address", default=None,
                   help="Ray cluster address (e.g. auto); default: start a local Ray with --workers CPUs")
    r.set_defaults(func=_run)

    st = sub.add_parser("status", help="which pairs of run folders are done, running, failed; an ETA")
    st.add_argument("run_folder", nargs="+",
                    help="a folder written by `bdi-ppl run`, or a folder of them (a suite's --out-dir); several: each, "
                         "then one line over all (a suite's ETA)")
    st.set_defaults(func=_status)

    f = sub.add_parser("figures", help="draw every thesis figure that applies to a run folder")
    f.add_argument("run_folder", help="a folder written by `bdi-ppl run`, or a folder of them (a suite's --out-dir)")
    f.add_argument("--out", default=None, help="where to write PNGs (default: RUN_FOLDER/figures; for a suite, "
                                               "OUT/<run folder's name>)")
    f.set_defaults(func=_figures)

    b = sub.add_parser("bench", help="run a script from benchmarks/ (e.g. mhgp_fit)")
    b.add_argument("name", help="benchmark name, e.g. mhgp_fit")
    b.add_argument("rest", nargs=argparse.REMAINDER, help="arguments passed to the benchmark")
    b.set_defaults(func=_bench)

    dg = sub.add_parser("diagnose", help="fit MHGP on small data, run NUTS on the same model, write a VI-vs-NUTS "
                                         "ArviZ report (markdown + PNGs)")
    dg.add_argument("--data", default=None, help="an .npz with S [N, Q], A [N, D] and optionally groups [N] (one "
                    "assignment per group) (default: two-branch toy data)")
    dg.add_argument("--groups", type=int, default=0,
                    help="toy data only: G (even) groups, row mod G, each on one branch, fitted with one assignment "
                         "per group as the registry fits one per demonstration (default: 0, one per point)")
    dg.add_argument("--n", type=int, default=60, help="points of the toy data (default: 60)")
    dg.add_argument("--components", type=int, default=2, help="M (default: 2)")
    dg.add_argument("--points", type=float, nargs="+", default=[0.5, 1.5, 2.5],
                    help="states to compare predictions at (flattened [P, Q]; default: 0.5 1.5 2.5)")
    dg.add_argument("--chains", type=int, default=4, help="NUTS chains, run one after another (default: 4)")
    dg.add_argument("--samples", type=int, default=500, help="NUTS draws per chain (default: 500)")
    dg.add_argument("--warmup", type=int, default=500, help="NUTS warm-up steps per chain (default: 500)")
    dg.add_argument("--seed", type=int, default=0, help="seed of the data, the fit and NUTS (default: 0)")
    dg.add_argument("--hyper-priors", action="store_true",
                    help="sample the kernel hyperparameters under LogNormal(log θ_VI, 0.5) priors")
    dg.add_argument("--no-progress", action="store_true", help="hide NUTS's progress bars")
    dg.add_argument("--out", default="runs/diagnose", help="report folder (default: runs/diagnose)")
    dg.set_defaults(func=_diagnose)

    t = sub.add_parser("teleop", help="a human study on a 2-D or UR5e task: the person demonstrates in a window, the "
                                      "loop hands over to them; every episode is recorded (needs the teleop extra)")
    t.add_argument("--task", default="aperture", help="a 2-D task (aperture, aperture_v1, wall_wide, wall_complex) "
                                                      "or a UR5e task (ur5e_shaft_reach, ur5e_ring_threading_sim, ...)")
    t.add_argument("--loop", default="onpolicy", choices=("onpolicy", "disturbance"),
                   help="which loop (default onpolicy)")
    t.add_argument("--method", default=None,
                   help="a method of that loop (default DP-OnIL_UCB for onpolicy, MHGP-BDI for disturbance)")
    t.add_argument("--out", default="runs/teleop", help="run folder (default runs/teleop)")
    t.add_argument("--demonstrator", default="anonymous", help="the person's id, written into the recording")
    t.add_argument("--input", default=None, choices=("mouse", "keyboard", "gamepad", "scripted", "scripted-gamepad"),
                   help="mouse: leader-following (2-D tasks; their default); keyboard (UR5e tasks' default) / "
                        "gamepad: velocity joystick; scripted: a simulated person (the task's expert) posts the "
                        "events, for trying it headless")
    t.add_argument("--viewer", default="window", choices=("window", "passive"),
                   help="UR5e tasks: window (MuJoCo rendered offscreen into the pygame window; runs headless) or "
                        "passive (MuJoCo's passive viewer; needs a display)")
    t.add_argument("--render-every", type=int, default=1,
                   help="UR5e tasks: re-render the 3-D view at most every N frames (default 1: whenever the arm "
                        "moved; raise it on a slow CPU)")
    t.add_argument("--shadows", action="store_true",
                   help="UR5e tasks: draw shadows in the 3-D view (slower without a GPU)")
    t.add_argument("--practice", action="store_true",
                   help="first practise, low to high risk, 5 successes in a row each")
    t.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    t.add_argument("--fps", type=float, default=20.0, help="steps per second while the person drives (default 20)")
    t.add_argument("--no-y", action="store_true", help="in auto mode let the robot run without holding Y")
    t.add_argument("--idle-timeout", type=float, default=None, help="stop after this many seconds without input")
    t.add_argument("--no-minari", action="store_true", help="do not export the recording as a Minari dataset")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="loop_config.KEY=VALUE (e.g. loop_config.num_iterations=2) or hyperparameters.KEY=VALUE")
    t.set_defaults(func=_teleop)

    rp = sub.add_parser("replay", help="draw a teleop recording (.npz or Minari dataset) as a PNG, "
                                       "with an episode table")
    rp.add_argument("file", help="a recording.npz, a Minari dataset folder, or a dataset id under "
                                 "$MINARI_DATASETS_PATH")
    rp.add_argument("--out", default=None, help="PNG path (default: FILE with .png)")
    rp.set_defaults(func=_replay)
    sb = sub.add_parser("sbc", help="simulation-based calibration of MHGP's variational posterior (rank "
                                    "histograms, uniformity tests); resumes if interrupted")
    sb.add_argument("--replications", type=int, default=100, help="simulate-fit-rank replications (default: 100)")
    sb.add_argument("--draws", type=int, default=99, help="posterior draws L per replication (default: 99)")
    sb.add_argument("--bins", type=int, default=10,
                    help="histogram / chi-square bins; must divide draws + 1 (default: 10)")
    sb.add_argument("--n", type=int, default=40, help="inputs evenly spaced on [0, 3] (default: 40)")
    sb.add_argument("--components", type=int, default=2, help="M (default: 2)")
    sb.add_argument("--beta", type=float, default=1.0, help="stick concentration of the simulation (default: 1)")
    sb.add_argument("--points", type=float, nargs="+", default=[0.5, 1.5, 2.5],
                    help="states at which g and f are ranked (default: 0.5 1.5 2.5)")
    sb.add_argument("--seed", type=int, default=0, help="root seed (default: 0)")
    sb.add_argument("--figure", default=None, help="where to write the rank histograms (default: OUT/sbc_ranks.png)")
    sb.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    sb.add_argument("--out", default="runs/sbc", help="run folder (default: runs/sbc)")
    sb.set_defaults(func=_sbc)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    import warnings

    # ArviZ 0.23 announces its 1.0 refactor at the first import of each day: nothing a user of the CLI can act on,
    # and it would stand before the one line a user error prints
    warnings.filterwarnings("ignore", message=r"\s*ArviZ is undergoing a major refactor", category=FutureWarning)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as e:
        if args.debug:
            raise
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    except BrokenPipeError:  # the reader went away (``bdi-ppl status RUN | head``): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python docs' recipe: no second error
        return 141


def console() -> None:
    """The ``bdi-ppl`` console script: :func:`main`, then exit with its status. An interrupted run exits at once,
    without the interpreter's shutdown: its finished pairs are on disk and its pool's workers were killed, and joining
    the process pool's threads at shutdown after that can block (seen once under load: the run had printed its
    message and did not exit within a minute)."""
    code = main()
    if code == INTERRUPTED:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
