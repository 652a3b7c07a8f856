"""The docs' results pages: one page per reproduced thesis figure or table, written from the study folders.

Each page holds, per study folder, the table that :mod:`paper_figures.compare` (or :mod:`paper_figures.subjects`)
prints for it, with the thesis's numbers beside ours and the Welch p-values, the figure the folder's ``figures/``
holds (drawn by ``bdi-ppl figures FOLDER``), the command that reruns the study, and the commits its pairs ran at
(each pair's result records its own). Table C.1 is read from the benchmark's committed rows. Nothing on a page is
typed by hand but the thesis's own numbers and the one-line description of each item in :data:`ITEMS`, so a number
on a page is its folder's number; ``tests/paper_figures/test_results.py`` regenerates a page and compares.

>>> # python -m paper_figures.results --out docs/results [--readme README.md]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bdi_ppl.report import welch_p
from bdi_ppl.study import load_results

__all__ = ["Item", "ITEMS", "render_item", "glance_rows", "write_pages", "command_options", "main"]

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Item:
    """One thesis figure or table: where we reproduce it, and what the thesis reports."""

    slug: str
    title: str
    what: str
    #: study folders (relative to the repo), each with the experiment config that made it
    folders: tuple[tuple[str, str], ...] = ()
    #: the figure file in each folder's ``figures/`` (None: the page shows no figure)
    figure: str | None = None
    #: "compare" (paper_figures.compare) or "subjects" (paper_figures.subjects)
    table: str = "compare"
    #: the thesis's numbers, as it reports them
    thesis: str = ""
    #: a note on how our setting differs from the thesis's
    note: str = ""
    #: the results key the at-a-glance row shows (None: the loop's headline, robot-autonomous success or test
    #: performance) and the method it is compared with (None: the best other method by that key)
    metric: str | None = None
    versus: str | None = None
    extra: dict = field(default_factory=dict)


_RS = "studies/robot_suite"
_FIG37 = ((f"{_RS}/ur5e_ring_threading_sim", "experiments/ur5e_ring_threading_sim.toml"),
          (f"{_RS}/metaworld_assembly_v2_fig3_7", "experiments/metaworld_assembly_v2_fig3_7.toml"))
_AP = (("studies/ch3_aperture_v1", "experiments/ch3_aperture_v1.toml"),)
#: ring threading v1 at the registry's settings, three seeds per subject (BC, EnsembleDAgger, DP-OnIL_UCB)
_RING12 = ("studies/ur5e_ring_threading_v1_seeds012", "experiments/ur5e_ring_threading_v1.toml")
_CH3_NOTE = ("Drawn on `aperture_v1`, the thesis's aperture geometry with inertia and the velocity observed, "
             "calibrated on BC alone ([the 2-D tasks](../tasks/2d.md)); on the thesis's own `aperture` BC already "
             "succeeds, so no gate can be seen to help.")
_WALL = (("studies/ch4_wall_wide", "experiments/ch4_wall_wide.toml"),
         ("studies/ch4_wall_wide_kappa", "experiments/ch4_wall_wide_kappa.toml"),
         ("studies/ch4_wall_wide_kappa_svi", "experiments/ch4_wall_wide_kappa.toml"),
         ("studies/ch4_wall_complex_kappa", "experiments/ch4_wall_complex_kappa.toml"),
         ("studies/ch4_wall_complex_kappa_svi", "experiments/ch4_wall_complex_kappa.toml"))
_WALL_NOTE = ("`ch4_wall_wide` has the precise demonstrator (motor noise κ = 0.1); the `_kappa` folders the human-like "
              "one (κ* = 0.4, calibrated on the baselines). The `_svi` folders are the same studies with the GP rows "
              "fitted by the SVI engine, the registry's default; the others by the collapsed engine (each folder's "
              "\"GP rows fitted by\" line).")

ITEMS: tuple[Item, ...] = (
    Item("figure_3_3", "Figure 3.3", "the learned precision Pre(s) over the demonstrated states", _AP, "fig3_3.png",
         thesis="qualitative: the precision is high where the demonstrator slowed down (the apertures)",
         note=_CH3_NOTE),
    Item("figure_3_4", "Figure 3.4", "the risk Risk(s) = Pre(s) · σ²(s) and the states handed to the expert",
         _AP, "fig3_4.png", thesis="qualitative: hand-overs concentrate where the clearance is small",
         note=_CH3_NOTE),
    Item("figure_3_5", "Figure 3.5", "on-policy demonstration success and robot-autonomous success per iteration",
         _AP, "fig3_5.png",
         thesis="aperture task: DP-OnIL_UCB 96 % on-policy demonstration success and 100 % robot-autonomous",
         note=_CH3_NOTE),
    Item("figure_3_7", "Figure 3.7", "ring threading in simulation: success per method over the iterations",
         _FIG37, "fig3_5.png",
         thesis="DP-OnIL_UCB 93.3 % robot-autonomous success, the only method above 90 %",
         note="Ours on the simulated UR5e ring threading and on metaworld's assembly with a 4 mm clearance."),
    Item("figure_4_5", "Figure 4.5", "the learned policy and the injected disturbance on the wall-avoidance tasks",
         _WALL, "fig4_5.png", thesis="qualitative: the disturbance is small near the apertures, large in open space",
         note=_WALL_NOTE),
    Item("figure_4_6", "Figure 4.6", "the injected disturbance level near and away from the apertures",
         _WALL, "fig4_6.png", thesis="qualitative: MHGP-BDI injects less near the apertures than away from them",
         note=_WALL_NOTE),
    Item("figure_4_7", "Figure 4.7", "demonstration success and task performance per method, wall avoidance",
         _WALL, "fig4_7.png",
         thesis="every method demonstrates reliably; uni-modal methods below 50 % task performance, the "
                "multi-modal ones near 100 %", note=_WALL_NOTE),
    Item("table_3_1", "Table 3.1", "on-policy demonstration and robot-autonomous success over four subjects",
         ((f"{_RS}/ur5e_shaft_reach_ch3_v2", "experiments/ur5e_shaft_reach_ch3_v2.toml"),
          (f"{_RS}/ur5e_ring_threading_v1", "experiments/ur5e_ring_threading_v1.toml"), _RING12), "subjects.png",
         table="subjects",
         thesis="shaft reach: DP-OnIL_UCB 100 / 82.5 / 42.5 (on-policy demo / autonomous / ...), BC 0; "
                "ring threading: 100 / 85 / 55, BC 0 (the thesis's means are in the table's thesis columns)"),
    Item("table_3_2", "Table 3.2", "interventions per method over four subjects",
         ((f"{_RS}/ur5e_shaft_reach_ch3_v2", "experiments/ur5e_shaft_reach_ch3_v2.toml"),
          (f"{_RS}/ur5e_ring_threading_v1", "experiments/ur5e_ring_threading_v1.toml"), _RING12), "subjects.png",
         table="subjects",
         thesis="DP-OnIL_UCB 10.5 (shaft reach) and 16.0 (ring threading) interventions; EnsembleDAgger 16.5 / 20.3",
         metric="interventions", versus="EnsembleDAgger"),
    Item("table_4_4", "Table 4.4", "test success on the simulated UR5e tasks (5 seeds)",
         ((f"{_RS}/ur5e_table_sweep", "experiments/ur5e_table_sweep.toml"),
          (f"{_RS}/ur5e_shaft_reach", "experiments/ur5e_shaft_reach.toml"),
          (f"{_RS}/ur5e_shaft_insertion", "experiments/ur5e_shaft_insertion.toml")), "fig4_7.png",
         thesis="table sweep: MHGP-BDI and MGP-BDI 20/20; shaft reach and shaft insertion: MHGP-BDI 10/10, the "
                "uni-modal methods 0/10 (every method's numbers are in the tables' thesis columns)"),
    Item("table_4_5", "Table 4.5", "shaft insertion over four subjects",
         ((f"{_RS}/ur5e_shaft_insertion_subjects", "experiments/ur5e_shaft_insertion_subjects.toml"),),
         "subjects.png", table="subjects", thesis="MHGP-BDI 95 ± 5 %, MGP-BC 40 ± 15.8 %"),
    Item("table_c_1", "Table C.1", "MHGP optimisation and prediction time over N and M", (), None, table="bench",
         thesis="optimisation loop 2.3-49.2 s and prediction 5.5-100 ms on an Intel i9-9900K (the thesis columns)",
         extra={"rows": "benchmarks/results/tableC1_weighted_pivots.json",
                "command": "python benchmarks/mhgp_fit.py --json benchmarks/results/tableC1_weighted_pivots.json"}),
    Item("table_c_2", "Table C.2", "MHGP-BDI's sensitivity to M, the lengthscale and μ0 (wall_wide, 3 seeds)",
         (("studies/tableC2_sensitivity", "experiments/tableC2_sensitivity.toml"),
          ("studies/tableC2_lengthscale_mechanism", "experiments/tableC2_lengthscale_mechanism.toml")), None,
         thesis="test execution 99 % at M = 2, 70 % at lengthscale × 10, 100 % in every other row"),
)


def _quiet(fn, *args):
    """Call a figure module's ``main`` without its printout."""
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*args)


def _table(kind: str, folder: Path) -> str:
    """The folder's table as its script prints it (written to a scratch file, not into the folder)."""
    from paper_figures import compare, subjects

    with tempfile.TemporaryDirectory() as tmp:
        if kind == "subjects":
            # subjects draws its bars too: into the scratch folder, the committed figure is the folder's own
            return _quiet(subjects.main, argparse.Namespace(run_folder=str(folder), out=f"{tmp}/subjects.png"))["table"]
        return _quiet(compare.main, argparse.Namespace(run_folder=str(folder), out=f"{tmp}/compare.md"))["table"]


def _toml(value) -> str:
    """``value`` as a TOML literal for ``--set`` (JSON's numbers, booleans, strings and arrays are TOML's too)."""
    return json.dumps(value)


def command_options(folder: Path, config: str, root: Path = ROOT) -> str:
    """The ``bdi-ppl run`` options that make ``config`` run what ``folder`` holds: ``--methods`` when its pairs are of
    some of the config's methods, a ``--set`` for its seeds and for every hyperparameter of those methods it ran with
    otherwise (its ``config.json`` against the shipped config's); empty when it ran the config as shipped."""
    from bdi_ppl.config import load_config

    ran, shipped = json.loads((folder / "config.json").read_text()), load_config(root / config)
    out = []
    done = {r["method"] for r in load_results(folder)[1]}  # `--methods` picks runs; the folder keeps every method
    names = [m for m in dict.fromkeys(r["method"] for r in ran["runs"]) if m in done]
    if len(names) < len(dict.fromkeys(r["method"] for r in shipped["runs"])):
        out.append("--methods " + " ".join(names))
    if ran["seeds"] != shipped["seeds"]:
        out.append(f"--set 'seeds={_toml(ran['seeds'])}'")
    for method, params in sorted(ran.get("hyperparameters", {}).items()):
        if method not in names:
            continue
        own = shipped.get("hyperparameters", {}).get(method, {})
        out += [f"--set 'hyperparameters.{method}.{k}={_toml(v)}'" for k, v in sorted(params.items())
                if own.get(k) != v]
    return "".join(f" {o}" for o in out)


def _commits(folder: Path) -> str:
    """The commits the folder's pairs ran at (each result records its own), most pairs first, and the start date."""
    counts = Counter(r.get("git_commit", "unrecorded")[:7] for r in load_results(folder)[1])
    meta = json.loads((folder / "meta.json").read_text())
    runs = ", ".join(f"`{c}` ({n} pair{'s' * (n != 1)})" for c, n in counts.most_common())
    return f"started {meta.get('started', '?')[:10]}; pairs ran at {runs}"


_ENGINES = {"svi": "the SVI engine", "collapsed": "the collapsed engine"}


def _engines(folder: Path) -> str | None:
    """Which engine fitted the folder's chapter-4 GP rows, as their pairs recorded it (a pair recorded before the
    registry had ``engine`` ran the collapsed one), or None for a folder without GP rows."""
    from bdi_ppl.methods import ADDED_LATER

    counts = Counter(r["hyperparameters"].get("engine", ADDED_LATER["engine"]) for r in load_results(folder)[1]
                     if "num_components" in (r.get("hyperparameters") or {}))
    if not counts:
        return None
    return ", ".join(f"{_ENGINES.get(e, e)} (`engine=\"{e}\"`, {n} pair{'s' * (n != 1)})"
                     for e, n in counts.most_common())


def _rel(path: Path, start: Path) -> str:
    return os.path.relpath(path, start).replace(os.sep, "/")


def render_item(item: Item, out_dir: str | Path, root: str | Path = ROOT) -> str:
    """The markdown page of ``item``; figure links are relative to ``out_dir`` (where the page is written)."""
    root, out_dir = Path(root), Path(out_dir)
    lines = [f"# {item.title}: {item.what}", "",
             "*Generated by `python -m paper_figures.results` from the study folders; do not edit.*", "",
             f"**The thesis:** {item.thesis}.", ""]
    if item.note:
        lines += [item.note, ""]
    if item.table == "bench":
        from benchmarks.mhgp_fit import collapsed_table

        rows = json.loads((root / item.extra["rows"]).read_text())["rows"]
        lines += ["Synthetic two-aperture trajectories (2-D states and actions), each cell in its own process, one "
                  "thread, on this project's 2-core CPU machine; the thesis's times are beside ours. \"loop\" is one "
                  "E-step to convergence plus one M-step at the fitted state.", "",
                  collapsed_table(rows).rstrip(), "",
                  f"**Command:** `{item.extra['command']}` (rows: `{item.extra['rows']}`).", ""]
        return "\n".join(lines)
    for rel, config in item.folders:
        folder = root / rel
        name = Path(rel).name
        lines += [f"## `{name}`", "",
                  f"**Command:** `bdi-ppl run {config}{command_options(folder, config, root)} --out {rel} "
                  "--workers 2`, then "
                  f"`python -m paper_figures.{'subjects' if item.table == 'subjects' else 'compare'} {rel}` "
                  f"and `bdi-ppl figures {rel}`.", "",
                  f"**Run folder:** `{rel}` ({_commits(folder)}).", "",
                  *([f"**GP rows fitted by:** {engines}.", ""] if (engines := _engines(folder)) else []),
                  "Mean ± std over seeds (subjects: over the four subjects); p: two-sided Welch t-test against the "
                  "proposed method.", "",
                  _table(item.table, folder).strip().replace("\n## ", "\n### "), ""]
        if item.figure is not None and (folder / "figures" / item.figure).exists():
            lines += [f"![{item.title}, {name}]({_rel(folder / 'figures' / item.figure, out_dir)})", ""]
    return "\n".join(lines)


def _headline(folder: Path, metric: str | None = None, versus: str | None = None) -> tuple[str, str]:
    """(the proposed method's ``metric``, the compared method's) of one folder, as mean over seeds; by default the
    loop's headline metric (in %) against the best other method."""
    from paper_figures._common import RunFolder

    run = RunFolder(folder)
    onpolicy = run.cfg["loop"] == "onpolicy"
    key, proposed = ("autonomous_success", "DP-OnIL_UCB") if onpolicy else ("test_performance", "MHGP-BDI")
    key = metric or key
    scale = 1.0 if key == "interventions" else 100.0
    # a run's label without its sweep point ("BC subject=subject_a" -> "BC") pools a swept method over the sweep; a
    # labelled variant of a method that also runs plainly ("DP-OnIL_UCB_pos" beside "DP-OnIL_UCB") is its own row,
    # the labelled variants of a method that does not (Table C.2's "M=2", ...) pool under the method
    bases = {label.split(" ")[0] for label in run.labels}
    by_method: dict[str, list[float]] = {}
    method_of: dict[str, str] = {}
    for label in run.labels:
        for r in run.by_label[label]:
            if not r.get("learning_failure"):
                row = label.split(" ")[0] if r["method"] in bases else r["method"]
                by_method.setdefault(row, []).append(r[key])
                method_of[row] = r["method"]
    if proposed not in by_method:
        return "—", "—"
    others = {m: v for m, v in by_method.items()  # other methods, not the proposed one's variants or relatives
              if method_of[m] != proposed and not m.startswith(proposed.split("_")[0])}
    if versus is not None:
        best = versus if versus in others else None
    else:
        best = max(others, key=lambda m: np.mean(others[m])) if others else None
    ours = f"{proposed} {scale * np.mean(by_method[proposed]):.1f}"
    if best is None:
        return ours, "—"
    p = welch_p(by_method[proposed], others[best])
    return ours, f"{best} {scale * np.mean(others[best]):.1f}" + (f" (p = {p:.2g})" if np.isfinite(p) else "")


def glance_rows(root: str | Path = ROOT, link: str = "docs/results") -> list[str]:
    """The results-at-a-glance table: one row per item, the thesis beside the proposed method and the best other
    method in each folder (robot-autonomous success on the on-policy loop, test performance on the other, in %), or
    the item's own ``metric`` against its ``versus`` method (Table 3.2: interventions against EnsembleDAgger)."""
    root = Path(root)
    rows = ["| thesis | what | thesis reports | ours: proposed method | ours: best other method | page |",
            "|---|---|---|---|---|---|"]
    for item in ITEMS:
        if item.table == "bench":
            rows_ = json.loads((root / item.extra["rows"]).read_text())["rows"]
            ours = f"loop {min(r['loop_s'] for r in rows_):.2f}-{max(r['loop_s'] for r in rows_):.2f} s"
            rows.append(f"| {item.title} | {item.what} | {item.thesis} | {ours} | — | "
                        f"[page]({link}/{item.slug}.md) |")
            continue
        cells_ours, cells_best = [], []
        for rel, _ in item.folders:
            ours, best = _headline(root / rel, item.metric, item.versus)
            cells_ours.append(f"{Path(rel).name}: {ours}")
            cells_best.append(best)
        rows.append(f"| {item.title} | {item.what} | {item.thesis} | {'; '.join(cells_ours)} | "
                    f"{'; '.join(cells_best)} | [page]({link}/{item.slug}.md) |")
    return rows


_START, _END = "<!-- results-at-a-glance: generated by python -m paper_figures.results -->", "<!-- end -->"


def write_pages(out: str | Path, root: str | Path = ROOT, readme: str | Path | None = None) -> list[Path]:
    """Write every item's page and the index into ``out``; with ``readme``, refresh its results-at-a-glance table
    (between the marker comments)."""
    out, root = Path(out), Path(root)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for item in ITEMS:
        path = out / f"{item.slug}.md"
        path.write_text(render_item(item, out, root), encoding="utf-8")
        paths.append(path)
    index = ["# Results", "", "One page per reproduced thesis figure or table, generated from the study folders "
             "under `studies/` by `python -m paper_figures.results`. Robot-autonomous success (chapter 3) and "
             "test performance (chapter 4) in %, the mean over a folder's pairs (seeds, or subjects); p: Welch's "
             "test over them.", "",
             *glance_rows(root, link="."), "", "```{toctree}", ":maxdepth: 1", ":hidden:", "",
             *[item.slug for item in ITEMS], "```", ""]
    (out / "index.md").write_text("\n".join(index), encoding="utf-8")
    if readme is not None:
        readme = Path(readme)
        text = readme.read_text(encoding="utf-8")
        if _START not in text or _END not in text.split(_START, 1)[1]:
            raise ValueError(f"readme {str(readme)!r} has no results-at-a-glance markers ({_START} ... {_END})")
        head, rest = text.split(_START, 1)
        tail = rest.split(_END, 1)[1]
        readme.write_text(head + _START + "\n" + "\n".join(glance_rows(root)) + "\n" + _END + tail, encoding="utf-8")
    return [out / "index.md", *paths]


def main(argv: list[str] | None = None) -> list[Path]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/results", help="the folder the pages are written into")
    p.add_argument("--readme", default=None, help="also refresh this README's results-at-a-glance table")
    args = p.parse_args(argv)
    return write_pages(args.out, readme=args.readme)


if __name__ == "__main__":
    main(sys.argv[1:])
