"""The docs' method pages, one per registry row, written from :mod:`bdi_ppl.methods` and the thesis's tables.

The hyperparameter table of each page is the registry's ``defaults`` beside the thesis's value (Tables A.1-A.6,
C.3-C.5), so a page cannot drift from the code; the equations and the reasons for each deviation are the text of
:data:`PAGES`.

>>> # python -m paper_figures.method_pages --out docs/methods
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bdi_ppl.methods import LOOPS, get_method, list_methods

__all__ = ["PAGES", "page", "write_pages", "main"]

_DP_ONIL = r"""
The precision estimator is a heteroscedastic regression of the demonstrator's speed $v_t$ (3.1), fitted by its
negative log-likelihood (3.2)-(3.3):

$$V_\lambda(v_t \mid \mathbf{s}_t) = \mathcal{N}(v_t \mid \mu_\lambda(\mathbf{s}_t), \sigma_\lambda^2(\mathbf{s}_t)),
\qquad \lambda' = \arg\min_\lambda \mathbb{E}_{\mathcal{D}}\Big[\sum_t -\log \mathcal{N}(v^*_t \mid
\mu_\lambda(\mathbf{s}_t), \sigma^2_\lambda(\mathbf{s}_t))\Big].$$

The risk (3.4) is the precision times the ensemble's variance, and the gate (3.5) hands control to the human where it
exceeds $\chi$:

$$\mathrm{Risk}(\mathbf{s}_t) = \mathrm{Pre}_{\chi'}(\mathbf{s}_t)\,\sigma^2_{\theta^L}(\mathbf{s}_t), \qquad
g(\mathbf{s}_t; \chi) = \mathbb{1}[\mathrm{Risk}(\mathbf{s}_t) > \chi].$$

The expert's labels are kept only where the gate is on (3.6), and policy and precision are refit on the aggregate
(Algorithm 2). `bdi_ppl.models.PrecisionEstimator`, `bdi_ppl.models.CollisionRisk`, `bdi_ppl.loops.gates`.
"""

_MHGP = r"""
The policy is a stick-breaking mixture of GPs with one log-GP noise process (4.14)-(4.19):

$$p(\mathbf{a}^* \mid \mathbf{g}, \{\mathbf{f}^{(m)}\}, \mathbf{Z}) = \prod_{n}\prod_{m}
\mathcal{N}(a^*_n \mid f^{(m)}_n, e^{g_n})^{Z_{nm}}, \quad
\mathbf{f}^{(m)} \sim \mathcal{N}(\mathbf{0}, \mathbf{K}^{(m)}_f), \quad
\mathbf{g} \sim \mathcal{N}(\mu_0 \mathbf{1}, \mathbf{K}_g), \quad v_m \sim \mathrm{Beta}(1, \beta).$$

The variational bound (4.20)-(4.26; B.15-B.17) is maximised by the closed-form updates of Appendix B and an M-step
on the hyperparameters. The predictive of component $m$ (4.31)-(4.33) and the component selection (4.34):

$$\mu^{(m)}_* = \mathbf{k}^{(m)\top}_{f*}(\mathbf{K}^{(m)}_f + \mathbf{R}^{-1})^{-1}\mathbf{a}^*, \qquad
\sigma^{2(m)}_* = c^{2(m)}_* + \exp(\mu_{g*} + \sigma^2_{g*}/2), \qquad
\hat m = \arg\max_m 1/\sigma^{2(m)}_*.$$

The disturbance injected in the next demonstrations is $\exp(\mu_{g*}(\mathbf{s}))$: small where the demonstrator
was careful (Algorithm 4). `bdi_ppl.mhgp.MHGP`, `bdi_ppl.loops.run_disturbance_loop`.
"""

_DART = r"""
DART (2.8) injects a state-independent Gaussian disturbance whose covariance is the maximum-likelihood deviation of
the learned policy from the expert's actions:

$$\sigma^2_{k+1} = \arg\max_{\sigma^2} \mathbb{E}_{p(\tau \mid \pi^*, \sigma^2_k)}\Big[\sum_t
\mathbb{E}_{\pi^R_k(a'_t \mid \mathbf{s}_t)} \log \mathcal{N}(a'_t \mid a_t, \sigma^2)\Big].$$

`bdi_ppl.inference.dart_covariance`.
"""

_BC = r"""
Behaviour cloning fits the policy to the demonstrated (state, action) pairs by maximum likelihood (2.3) and injects
nothing. In chapter 3 it is the on-policy loop with an always-expert gate, so it receives exactly as many expert
actions as the on-policy methods.
"""

#: thesis section, table, the thesis's values (registry key -> value; None: the thesis has no such parameter), the
#: reasons for the registry's deviations, and the method's equations
_NN3 = {"hidden": (64, 64), "activation": "hardswish", "lr": 1e-3, "weight_decay": 1e-5, "batch_size": 100,
        "optimizer": "adam"}
#: what (4.34), (4.16), C.2.1 and Appendix B fix for the GP rows (one cold start, selection (4.34), one assignment per
#: transition, q(f) in closed form)
_GP_THESIS = {"warm_start": False, "select": "variance", "assignments": "transition", "restarts": 1,
              "engine": "collapsed"}
_GP3 = {"beta": 100.0, "lengthscale_init": 1.0, "mu0_init": 0.01, **_GP_THESIS}
_WHY_GP = {
    "select": "(4.34) among the components holding ≥ 10 % of the local responsibility: (4.34) alone follows a flat "
              "component on the two-route check (Deviations page).",
    "warm_start": "EM starts from a uni-modal fit's hyperparameters; the thesis's cold start locks into over-smooth "
                  "components on wall_complex.",
    "assignments": "one mixture assignment per demonstration; the thesis's per-transition (4.16) lets components "
                   "absorb motor noise and leaves the noise GP flat.",
    "continue_fits": "each iteration's fit continues from the previous one: the same bound, a quarter of the fit time.",
    "max_rank": "a rank budget of 256 inducing inputs per factor (Titsias bound, a valid lower bound of the thesis's).",
    "engine": "the bound (B.15)-(B.17) in a sparse family, fitted by stochastic variational inference on minibatches "
              "of whole demonstrations (memoized natural-gradient updates); the thesis's inference, q(f) in closed "
              "form, is `engine=\"collapsed\"`, 15-40 times slower at 10,000 points for the same policies (SVI guide).",
    "num_inducing": "inducing inputs per GP of the SVI engine (at most the points fitted).",
    "svi_max_epochs": "the SVI engine's budget of passes over the data (its relative-change rule may stop it sooner).",
    "episode_gate": "a test episode keeps to the components its own steps support (one assignment per "
                    "demonstration).",
}
_WHY_NN3 = {"input_std_floor": "states are standardised with a 0.01 floor on a column's spread; the thesis does not "
                               "say how states are scaled.",
            "constant_actions": "an action dimension held constant in the demonstrations is predicted as that "
                                "constant (the exact ML fit).",
            "binary_actions": "a two-valued action dimension (a gripper) executes the more probable value."}

PAGES: dict[tuple[str, str], dict[str, Any]] = {
    ("disturbance", "BC"): dict(section="2.2, 4.4", table="C.4", eq=_BC, thesis={
        "hidden": (64, 64), "activation": "tanh", "lr": 1e-2, "weight_decay": 1e-5, "batch_size": 128}),
    ("disturbance", "DART"): dict(section="2.3", table="C.4", eq=_DART, thesis={
        "hidden": (64, 64), "activation": "tanh", "lr": 1e-2, "weight_decay": 1e-5, "batch_size": 128}),
    ("disturbance", "CVAE-BC"): dict(section="4.4", table="C.5", eq=_BC, thesis={
        "hidden": (64, 64), "lr": 1e-3, "weight_decay": 1e-5, "batch_size": 64, "latent_dim": 5}),
    **{("disturbance", n): dict(section="4.4 (Table 4.3)", table="C.3", eq=_MHGP, why=_WHY_GP,
                                thesis={"num_components": m, "lengthscale_init": 1.0,
                                        **({"beta": 100.0} if m > 1 else {}),
                                        **({"mu0_init": 0.01} if h else {}),
                                        "heteroscedastic": h, "inject": inj, **_GP_THESIS})
       for n, m, h, inj in [("UGP-BC", 1, False, False), ("UGP-BDI", 1, False, True), ("UHGP-BDI", 1, True, True),
                            ("MGP-BC", 5, False, False), ("MGP-BDI", 5, False, True)]},
    ("disturbance", "MHGP-BDI"): dict(section="4.3", table="C.2 (C.2.1)", eq=_MHGP, why=_WHY_GP, thesis={
        "num_components": 5, "heteroscedastic": True, "inject": True, **_GP3}),
    ("onpolicy", "BC"): dict(section="3.5", table="A.3", eq=_BC, why=_WHY_NN3, thesis=_NN3),
    ("onpolicy", "DAgger"): dict(section="3.2 (Algorithm 1)", table="A.4", why=_WHY_NN3, thesis=_NN3,
                                 eq="DAgger's gate hands control to the expert at random with probability "
                                    "$\\delta_k = \\delta_0^k$ in iteration $k$ (Algorithm 1)."),
    ("onpolicy", "EnsembleDAgger"): dict(section="3.5", table="A.2", why=_WHY_NN3, thesis={**_NN3, "num_heads": 5},
                                         eq="The gate is (3.5) on $\\mathrm{Risk}(\\mathbf{s}) = "
                                            "\\sigma^2_{\\theta^L}(\\mathbf{s})$ alone: the ensemble's variance."),
    ("onpolicy", "ThriftyDAgger"): dict(section="3.5", table="A.5", why=_WHY_NN3, thesis={
        **_NN3, "num_heads": 5, "q_batch_size": 50, "q_gamma": 0.9999},
        eq="The gate combines novelty (the ensemble's variance) with a learned Q-function's risk of failure."),
    ("onpolicy", "HG-DAgger"): dict(section="3.5", table="A.6", why=_WHY_NN3, thesis=_NN3,
                                    eq="The (here algorithmic) expert decides when to intervene."),
    ("onpolicy", "DP-OnIL_mu"): dict(section="3.4", table="A.1", eq=_DP_ONIL, why=_WHY_NN3, thesis={
        **_NN3, "num_heads": 5, "precision_lr": 1e-3, "precision_weight_decay": 2.5e-3}),
    ("onpolicy", "DP-OnIL_UCB"): dict(section="3.4", table="A.1", eq=_DP_ONIL, why=_WHY_NN3, thesis={
        **_NN3, "num_heads": 5, "precision_lr": 1e-3, "precision_weight_decay": 2.5e-3}),
}


def _fmt(v: Any) -> str:
    return "—" if v is None else f"`{v!r}`" if not isinstance(v, str) else f"`{v}`"


def _slug(loop: str, name: str) -> str:
    return f"{'ch4' if loop == 'disturbance' else 'ch3'}_{name.lower().replace('-', '_')}"


def page(loop: str, name: str) -> str:
    """The markdown of one method page: what it is, its equations, and its hyperparameters beside the thesis's."""
    spec = get_method(loop, name)
    info = PAGES[(loop, name)]
    chapter = "chapter 4, disturbance injection" if loop == "disturbance" else "chapter 3, on-policy"
    thesis, why = info.get("thesis", {}), info.get("why", {})
    lines = [f"# {name} ({chapter})", "",
             f"{spec.description[:1].upper() + spec.description[1:]}. Thesis section {info['section']}; "
             f"hyperparameters: Table {info['table']}. Registry row: `get_method({loop!r}, {name!r})`; a study "
             f"config overrides any of them under `[methods.\"{name}\"]` or with `--set`.", "",
             info["eq"].strip(), "",
             f"## Hyperparameters (the registry's defaults beside Table {info['table']})", "",
             "| hyperparameter | registry default | thesis | note |", "|---|---|---|---|"]
    for key, value in spec.defaults.items():
        t = thesis.get(key)
        differs = key in thesis and (tuple(t) if isinstance(t, list) else t) != (
            tuple(value) if isinstance(value, list) else value)
        note = "**deviates**" + (f": {why[key]}" if key in why else "") if differs else why.get(key, "")
        if not differs and key in why and key not in thesis:
            note = f"the package's addition: {why[key]}"
        lines.append(f"| `{key}` | {_fmt(value)} | {_fmt(t)} | {note} |")
    lines += ["", "Where the thesis gives no value (—) the setting is the package's own; the "
              "[deviations page](../deviations.md) says why each default differs.", ""]
    return "\n".join(lines)


def write_pages(out: str | Path) -> list[Path]:
    """Write every method page and the index of ``out``; returns the paths written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    index = ["# Methods", "", "One registry (`bdi_ppl/methods.py`) maps a thesis method name to its model, loop, gate "
             "and hyperparameters; the ablation tables are rows of it. These pages are written from it by "
             "`python -m paper_figures.method_pages --out docs/methods`.", ""]
    for loop in LOOPS:
        heading = ("Chapter 4: disturbance injection (Algorithms 3/4)" if loop == "disturbance"
                   else "Chapter 3: on-policy (Algorithms 1/2)")
        index += [f"## {heading}",
                  "", "| method | what it is | page |", "|---|---|---|"]
        for name in list_methods(loop):
            slug = _slug(loop, name)
            path = out / f"{slug}.md"
            path.write_text(page(loop, name), encoding="utf-8")
            paths.append(path)
            index.append(f"| {name} | {get_method(loop, name).description} | [{slug}]({slug}.md) |")
        index.append("")
    (out / "index.md").write_text("\n".join(index), encoding="utf-8")
    return [out / "index.md", *paths]


def main(argv: list[str] | None = None) -> list[Path]:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/methods", help="the folder the pages are written into")
    return write_pages(p.parse_args(argv).out)


if __name__ == "__main__":
    main(sys.argv[1:])
