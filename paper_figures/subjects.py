"""Tables 3.1/3.2 and 4.5: per method, mean ± std over the four simulated subjects (:mod:`bdi_ppl.envs.subjects`),
the thesis's numbers beside them (the config's ``[thesis]`` table: ``METRIC = {method: mean}`` and
``METRIC_std``), and two-sided Welch p-values against the proposed method (DP-OnIL_UCB on the on-policy loop,
MHGP-BDI on the disturbance loop) over the per-subject values.

A run folder's runs are grouped by their label without its ``subject=…`` part; a subject's value is the mean over
its seeds; the std over subjects is the population std (``ddof = 0``), as the thesis computes it (Table 4.5:
MGP-BC 5, 3, 6, 2 / 10 is "40.0 ± 15.8"). On the disturbance loop a learning failure has no test performance (the
thesis's "N/A"). Writes ``subjects.md`` (the per-subject values and the summary) and ``subjects.png`` (one bar
per subject and method, the thesis's mean as a black tick).

>>> # python -m paper_figures.subjects runs/ur5e_shaft_insertion_subjects
"""

from __future__ import annotations

import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from bdi_ppl.report import welch_p
from paper_figures._common import RunFolder, legend, parser, plt, save

#: per loop: the proposed method and the metrics (result key, column title, scale)
METRICS = {
    "onpolicy": ("DP-OnIL_UCB", [("onpolicy_success", "on-policy demo success %", 100.0),
                                 ("autonomous_success", "robot-autonomous %", 100.0),
                                 ("interventions", "interventions", 1.0)]),
    "disturbance": ("MHGP-BDI", [("final_demo_success", "demo success % (final attempts)", 100.0),
                                 ("test_performance", "test execution %", 100.0)]),
}


def subject_of(cfg: dict[str, Any], run: dict[str, Any]) -> str | None:
    """The simulated subject of a resolved config's run (its sweep value, else the config's ``[expert]``)."""
    return run.get("overrides", {}).get("expert", {}).get("subject", cfg.get("expert", {}).get("subject"))


def method_key(label: str) -> str:
    """A run label without its ``subject=…`` part (``"MGP-BC subject=subject_a"`` → ``"MGP-BC"``)."""
    return " ".join(t for t in label.split(" ") if not t.startswith("subject="))


def _value(r: dict[str, Any], key: str, loop: str) -> float:
    if loop == "onpolicy" and key == "onpolicy_success" and r["method"] == "BC":
        return float("nan")  # BC's episodes are the expert's own: no on-policy demonstration (the thesis's N/A)
    if loop == "disturbance" and r["learning_failure"] and key == "test_performance":
        return float("nan")
    v = r.get(key)
    return float("nan") if v is None else float(v)


def per_subject(run: RunFolder) -> tuple[dict[str, dict[str, dict[str, float]]], list[str], list[str]]:
    """``{metric: {method: {subject: value}}}`` (the mean over a subject's seeds), the methods and the subjects in
    config order. Raises a ``ValueError`` if the folder's runs name no subject."""
    loop = run.cfg["loop"]
    _, metrics = METRICS[loop]
    out: dict[str, dict[str, dict[str, float]]] = {k: defaultdict(dict) for k, _, _ in metrics}
    methods: list[str] = []
    subjects: list[str] = []
    for spec in run.cfg["runs"]:
        subject = subject_of(run.cfg, spec)
        if subject is None:
            raise ValueError(f"run_folder {run.path}: run {spec['label']!r} has no expert.subject; this report needs "
                             f"a study over subjects (sweep.expert.subject)")
        rs = run.by_label.get(spec["label"], [])
        if not rs:
            continue
        m = method_key(spec["label"])
        methods += [m] if m not in methods else []
        subjects += [subject] if subject not in subjects else []
        for key, _, _ in metrics:
            vals = [_value(r, key, loop) for r in rs]
            out[key][m][subject] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
    return {k: dict(v) for k, v in out.items()}, methods, subjects


def _ms(values: list[float], scale: float) -> str:
    v = np.asarray([x for x in values if np.isfinite(x)], float) * scale
    return "N/A" if v.size == 0 else f"{v.mean():.1f} ± {v.std():.1f}"


def _thesis(thesis: dict[str, Any], key: str, method: str, scale: float) -> str:
    mean = thesis.get(key, {}).get(method)
    if mean is None:
        return "—"
    std = thesis.get(f"{key}_std", {}).get(method)
    return f"{scale * mean:.1f}" + ("" if std is None else f" ± {scale * std:.1f}")


def main(args) -> dict[str, Any]:
    run = RunFolder(args.run_folder)
    loop = run.cfg["loop"]
    ref, metrics = METRICS[loop]
    values, methods, subjects = per_subject(run)
    thesis = run.cfg.get("thesis", {})
    ref_m = ref if ref in methods else None
    lines = [f"## {run.cfg['name']}: {len(subjects)} subjects ({', '.join(subjects)}), seeds {run.cfg['seeds']}", "",
             "Per subject (mean over its seeds):", "",
             "| subject | " + " | ".join(f"{m}: {title}" for m in methods for _, title, _ in metrics) + " |",
             "|---|" + "---|" * (len(methods) * len(metrics))]
    for s in subjects:
        cells = []
        for m in methods:
            for key, _, scale in metrics:
                v = values[key][m].get(s, float("nan"))
                cells.append("N/A" if not np.isfinite(v) else f"{scale * v:.1f}")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    lines += ["", f"Mean ± std over subjects (population std, as the thesis), the thesis's mean ± std, and the "
                  f"Welch p-value against {ref_m or ref} over the per-subject values:", "",
              "| method | " + " | ".join(f"{title} | thesis | p vs {ref}" for _, title, _ in metrics) + " |",
              "|---|" + "---|---|---|" * len(metrics)]
    summary: dict[str, dict[str, Any]] = {}
    for m in methods:
        cells, summary[m] = [], {}
        for key, _, scale in metrics:
            vals = [values[key][m].get(s, float("nan")) for s in subjects]
            p = float("nan") if ref_m is None or m == ref_m else welch_p(
                vals, [values[key][ref_m].get(s, float("nan")) for s in subjects])
            summary[m][key] = {"values": vals, "p": p}
            cells += [_ms(vals, scale), _thesis(thesis, key, m.split(" ")[0], scale),
                      "—" if m == ref_m else "n/a" if not np.isfinite(p) else f"{p:.2g}"]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    if "summary" in thesis:
        lines += ["", f"Thesis: {thesis['summary']}."]
    table = "\n".join(lines) + "\n"
    out = Path(args.out) if args.out else run.path / "figures" / "subjects.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".md").write_text(table)
    print(table)

    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.4), squeeze=False)
    width = 0.8 / max(len(subjects), 1)
    for ax, (key, title, scale) in zip(axes[0], metrics, strict=True):
        x = np.arange(len(methods))
        for j, s in enumerate(subjects):
            ax.bar(x + (j - (len(subjects) - 1) / 2) * width,
                   [np.nan_to_num(scale * values[key][m].get(s, np.nan)) for m in methods], width, label=s)
        for i, m in enumerate(methods):
            mean = thesis.get(key, {}).get(m.split(" ")[0])
            if mean is not None:
                ax.plot([i - 0.4, i + 0.4], [scale * mean] * 2, color="k", lw=2,
                        label="thesis (mean)" if i == 0 or "thesis (mean)" not in ax.get_legend_handles_labels()[1]
                        else None)
        ax.set_xticks(x, methods, rotation=20, fontsize=8)
        ax.set_title(title, fontsize=9)
    legend(axes[0, 0], fontsize=7)
    fig.suptitle(f"{run.cfg['name']}: per simulated subject", fontsize=10)
    path = save(fig, run, "subjects", out)
    return {"path": path, "values": values, "methods": methods, "subjects": subjects, "summary": summary,
            "table": table}


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
