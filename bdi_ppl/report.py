"""Tables a person can read: per method, mean ± std over seeds, and Welch t-tests against a reference."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

__all__ = ["summary_table", "mean_std", "welch_p"]


def mean_std(values: list[float], scale: float = 100.0) -> str:
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float) * scale
    if v.size == 0:
        return "n/a"
    return f"{v.mean():.1f} ± {v.std(ddof=1) if v.size > 1 else 0.0:.1f}"


def welch_p(a: list[float], b: list[float]) -> float:
    """Two-sided Welch t-test p-value over the finite values (nan when undefined: fewer than two values in a
    group, or no spread in either).

    .. math::  t = \\frac{\\bar a - \\bar b}{\\sqrt{s_a^2/n_a + s_b^2/n_b}}, \\quad
               \\nu = \\frac{(s_a^2/n_a + s_b^2/n_b)^2}{(s_a^2/n_a)^2/(n_a - 1) + (s_b^2/n_b)^2/(n_b - 1)}

    as ``scipy.stats.ttest_ind(a, b, equal_var=False)``, computed here because scipy warns of a precision loss
    whenever one group is constant (a method at 100 % on every seed), where the test is well defined.

    >>> f"{welch_p([0.1, 0.2, 0.15], [0.9, 0.95, 0.85]):.3g}", f"{welch_p([1.0, 1.0, 1.0], [0.5, 0.6, 0.7]):.3g}"
    ('5.17e-05', '0.0202')
    """
    from scipy.stats import t as student_t

    a_, b_ = np.asarray(a, float), np.asarray(b, float)
    a_, b_ = a_[np.isfinite(a_)], b_[np.isfinite(b_)]
    if a_.size < 2 or b_.size < 2 or (np.ptp(a_) == 0 and np.ptp(b_) == 0):
        return float("nan")
    va, vb = a_.var(ddof=1) / a_.size, b_.var(ddof=1) / b_.size
    t = (a_.mean() - b_.mean()) / np.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (a_.size - 1) + vb**2 / (b_.size - 1))
    return float(2.0 * student_t.sf(abs(t), df))


def _stars(p: float) -> str:
    if not np.isfinite(p):
        return ""
    return "***" if p < 5e-4 else "**" if p < 5e-3 else "*" if p < 5e-2 else ""


def _group(results: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    groups: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in results:
        groups[r["label"]].append(r)
    return groups


def summary_table(cfg: dict[str, Any], results: list[dict[str, Any]]) -> str:
    """The markdown table of a run folder (chapter-4 or chapter-3 columns by the config's loop)."""
    groups = _group(results)
    order = [r["label"] for r in cfg["runs"] if r["label"] in groups]
    lines = [f"## {cfg['name']}{' (quick)' if cfg.get('quick') else ''} — task {cfg['task']}, "
             f"seeds {cfg['seeds']}", ""]
    if cfg["loop"] == "disturbance":
        lines += ["| method | seeds | demo success % (final) | demo success % (all iters) | "
                  "task performance % | learning failures | trajectories | fit s / iter |",
                  "|---|---|---|---|---|---|---|---|"]
        for label in order:
            rs = groups[label]
            ok = [r for r in rs if not r["learning_failure"]]
            demo_all = [sum(i["successes"] for i in r["iterations"]) / max(1, sum(i["attempts"] for i in
                        r["iterations"])) for r in rs]
            fit = [i["fit_seconds"] for r in rs for i in r["iterations"] if np.isfinite(i["fit_seconds"])]
            lines.append(
                f"| {label} | {len(rs)} | {mean_std([r['final_demo_success'] for r in ok])} | "
                f"{mean_std(demo_all)} | {mean_std([r['test_performance'] for r in ok])} | "
                f"{sum(r['learning_failure'] for r in rs)}/{len(rs)} | "
                f"{np.mean([r['num_trajectories'] for r in rs]):.1f} | "
                f"{np.mean(fit) if fit else float('nan'):.2f} |")
        return "\n".join(lines)
    ref = next((lab for lab in order if "DP-OnIL_UCB" in lab), order[0] if order else None)
    lines += [f"| method | seeds | on-policy demo success % | robot-autonomous % | interventions | "
              f"expert actions | p vs {ref} (demo / auto) |", "|---|---|---|---|---|---|---|"]
    for label in order:
        rs = groups[label]
        demo, auto = [r["onpolicy_success"] for r in rs], [r["autonomous_success"] for r in rs]
        ref_rs = groups.get(ref, [])
        expert_only = rs[0]["method"] == "BC"  # BC's "episodes" are the expert's own: no on-policy demo
        p_demo = welch_p(demo, [r["onpolicy_success"] for r in ref_rs]) if label != ref else float("nan")
        p_auto = welch_p(auto, [r["autonomous_success"] for r in ref_rs]) if label != ref else float("nan")
        p_demo_txt = "—" if expert_only else f"{p_demo:.2g}{_stars(p_demo)}"
        ptxt = "—" if label == ref else f"{p_demo_txt} / {p_auto:.2g}{_stars(p_auto)}"
        demo_txt = "n/a (expert only)" if expert_only else mean_std(demo)
        lines.append(f"| {label} | {len(rs)} | {demo_txt} | {mean_std(auto)} | "
                     f"{np.mean([r['interventions'] for r in rs]):.1f} | "
                     f"{np.mean([r['expert_actions'] for r in rs]):.0f} | {ptxt} |")
    return "\n".join(lines)
