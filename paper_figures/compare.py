"""The measured table beside the thesis's numbers (the ``[thesis]`` table of a study config: the run folder's, updated
by the shipped config of the same name, :func:`thesis_numbers`).

>>> # python -m paper_figures.compare runs/ch3_aperture --out compare.md
"""

from __future__ import annotations

import sys

import numpy as np

from bdi_ppl.report import mean_std, welch_p
from paper_figures._common import RunFolder, parser, write_table

#: the thesis's robot tables report 10 (or 20) test executions; the studies run 100 and report both
FIRST = 10


def _pct(x: float | str | None) -> str:
    """A thesis number as a percentage; a string as the thesis writes it (``"N/A"``: no policy learned); "—" where
    the thesis gives none."""
    if x is None:
        return "—"
    return x if isinstance(x, str) else f"{100 * x:.0f}"


def first_tests(result: dict, n: int = FIRST) -> float | None:
    """Task performance over the first ``n`` final test episodes (``None`` for a record that kept no
    per-episode outcomes: runs before ``EvalResult.outcomes``)."""
    outcomes = (result.get("final_test") or {}).get("outcomes")
    return float(np.mean(outcomes[:n])) if outcomes else None


def _p(a: list[float], b: list[float]) -> str:
    """A two-sided Welch p-value, or "—" where it is undefined (fewer than two values, or no spread)."""
    p = welch_p(a, b)
    return f"{p:.2g}" if np.isfinite(p) else "—"


def _ref_name(ref: str | None, method: str) -> str:
    """The p-value column's reference: the label found, or the proposed method named as missing."""
    return ref if ref is not None else f"{method} (none in this folder yet)"


def thesis_numbers(cfg: dict) -> dict:
    """A run's ``[thesis]`` table: the one its folder recorded, updated by the shipped study config of the same name
    if there is one. The thesis's numbers are facts about the thesis, not about the run, and a config shipped later
    can carry more of them (a robot table's per-method numbers) than the folder recorded."""
    import tomllib

    from bdi_ppl.resources import experiments_dir

    thesis = dict(cfg.get("thesis", {}))
    try:
        shipped = experiments_dir() / f"{cfg.get('name', '')}.toml"
    except FileNotFoundError:  # an install without its study configs: the folder's record alone
        return thesis
    if cfg.get("name") and shipped.is_file():
        thesis.update(tomllib.loads(shipped.read_text()).get("thesis", {}))
    return thesis


def main(args) -> dict:
    run = RunFolder(args.run_folder)
    thesis = thesis_numbers(run.cfg)
    rows, data = [], {}
    if run.cfg["loop"] == "onpolicy":
        ref = run.find("DP-OnIL_UCB")
        head = ("| method | on-policy demo success % (measured) | thesis | robot-autonomous % (measured) | thesis | "
                f"interventions | p vs {_ref_name(ref, 'DP-OnIL_UCB')} (demo / auto) |\n|---|---|---|---|---|---|---|")
        for label in run.labels:
            rs = run.by_label[label]
            demo, auto = [r["onpolicy_success"] for r in rs], [r["autonomous_success"] for r in rs]
            expert_only = rs[0]["method"] == "BC"
            if ref and label != ref:
                pd = "—" if expert_only else _p(demo, [r["onpolicy_success"] for r in run.by_label[ref]])
                pa = _p(auto, [r["autonomous_success"] for r in run.by_label[ref]])
                p = f"{pd} / {pa}"
            else:
                p = "—"
            m = rs[0]["method"]
            rows.append(f"| {label} | {'n/a (expert only)' if expert_only else mean_std(demo)} | "
                        f"{_pct(thesis.get('onpolicy_success', {}).get(m))} | {mean_std(auto)} | "
                        f"{_pct(thesis.get('autonomous_success', {}).get(m))} | "
                        f"{np.mean([r['interventions'] for r in rs]):.0f} | {p} |")
            data[label] = {"demo": demo, "auto": auto}
    else:
        # Welch p-values against the proposed method, over the seeds that learned (a learning failure has no
        # final demonstrations and no test)
        ref = run.find("MHGP-BDI")
        ref_ok = [r for r in run.by_label.get(ref, []) if not r["learning_failure"]]
        # the thesis's per-method numbers (a robot table: demonstration success and test performance), if the
        # config has them, each beside ours
        beside = "demo_success" in thesis or "test_performance" in thesis
        t_demo, t_test = (" thesis |", " thesis |") if beside else ("", "")
        head = (f"| method | demo success % (final, 10 attempts) |{t_demo} task performance % | task performance %, "
                f"first {FIRST} tests |{t_test} learning failures | p vs {_ref_name(ref, 'MHGP-BDI')} (demo / task) "
                "|\n|---|---|---|---|---|---|" + ("---|---|" if beside else ""))
        for label in run.labels:
            rs = run.by_label[label]
            ok = [r for r in rs if not r["learning_failure"]]
            demo, task = [r["final_demo_success"] for r in ok], [r["test_performance"] for r in ok]
            p = "—" if not ref or label == ref else (
                f"{_p(demo, [r['final_demo_success'] for r in ref_ok])} / "
                f"{_p(task, [r['test_performance'] for r in ref_ok])}")
            m = rs[0]["method"]
            t_demo = f" {_pct(thesis.get('demo_success', {}).get(m))} |" if beside else ""
            t_test = f" {_pct(thesis.get('test_performance', {}).get(m))} |" if beside else ""
            rows.append(f"| {label} | {mean_std(demo)} |{t_demo} {mean_std(task)} | "
                        f"{mean_std([first_tests(r) for r in ok])} |{t_test} "
                        f"{sum(r['learning_failure'] for r in rs)}/{len(rs)} | {p} |")
            data[label] = ok
    table = head + "\n" + "\n".join(rows)
    if "summary" in thesis:
        table += f"\n\nThesis: {thesis['summary']}."
    write_table(run, "compare", [table], args.out)
    data["table"] = table
    return data


if __name__ == "__main__":
    main(parser(__doc__).parse_args(sys.argv[1:]))
