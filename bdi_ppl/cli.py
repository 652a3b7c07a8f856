"""``bdi-ppl``: the command line (demo, run, figures, bench)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

os.environ.setdefault("MUJOCO_GL", "egl")


def _demo(args: argparse.Namespace) -> int:
    from bdi_ppl.demo import run_demo

    run_demo(out=args.out, seed=args.seed, quick=not args.full)
    return 0


def _run(args: argparse.Namespace) -> int:
    from bdi_ppl.study import run_study

    run_study(args.config, out=args.out, methods=args.methods, seeds=args.seeds, quick=args.quick,
              overrides=args.set)
    return 0


def _repo_root() -> str:
    from pathlib import Path

    return str(Path(__file__).resolve().parent.parent)


def _figures(args: argparse.Namespace) -> int:
    if _repo_root() not in sys.path:  # paper_figures/ sits beside the package in the repository
        sys.path.insert(0, _repo_root())
    from paper_figures import draw_all  # type: ignore[import-not-found]

    for path in draw_all(args.run_folder, out=args.out):
        print(path)
    return 0


def _bench(args: argparse.Namespace) -> int:
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "benchmarks" / f"{args.name}.py"
    if not script.exists():
        raise SystemExit(f"bench: no benchmark named {args.name!r} (looked for {script})")
    sys.argv = [str(script), *args.rest]
    runpy.run_path(str(script), run_name="__main__")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bdi-ppl", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="roll out the experts and the quick studies; print what was found")
    d.add_argument("--out", default="runs/demo", help="output folder (default: runs/demo)")
    d.add_argument("--seed", type=int, default=0, help="root seed (default: 0)")
    d.add_argument("--full", action="store_true", help="larger episode counts (slower)")
    d.set_defaults(func=_demo)

    r = sub.add_parser("run", help="run a study config (TOML) into a run folder; resumes if interrupted")
    r.add_argument("config", help="path to a study config, e.g. experiments/ch4_wall_wide.toml")
    r.add_argument("--out", default=None, help="run folder (default: runs/<config name>)")
    r.add_argument("--methods", nargs="+", default=None, help="subset of the config's methods")
    r.add_argument("--seeds", type=int, nargs="+", default=None, help="subset of the config's seeds")
    r.add_argument("--quick", action="store_true", help="use the config's [quick] overrides")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value (TOML literal), e.g. --set loop_config.test_episodes=20")
    r.set_defaults(func=_run)

    f = sub.add_parser("figures", help="draw every thesis figure that applies to a run folder")
    f.add_argument("run_folder", help="a folder written by `bdi-ppl run`")
    f.add_argument("--out", default=None, help="where to write PNGs (default: RUN_FOLDER/figures)")
    f.set_defaults(func=_figures)

    b = sub.add_parser("bench", help="run a script from benchmarks/ (e.g. mhgp_fit)")
    b.add_argument("name", help="benchmark name, e.g. mhgp_fit")
    b.add_argument("rest", nargs=argparse.REMAINDER, help="arguments passed to the benchmark")
    b.set_defaults(func=_bench)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
