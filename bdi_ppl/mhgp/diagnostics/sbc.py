r"""Simulation-based calibration of :class:`~bdi_ppl.mhgp.MHGP`'s variational posterior (issue 15, item 3;
Talts et al. 2018, rank statistics in :mod:`~bdi_ppl.inference.sbc_ranks`).

For ``r = 1..R`` (:func:`replicate`):

1. **simulate** :math:`\theta_r` and data from the generative model (4.14)–(4.18) at fixed inputs
   :math:`s_n` (``n`` evenly spaced on ``[0, s_max]``, 1-D state, 1-D action, ``M`` components), with the
   prior sampler of the ArviZ export (:func:`~bdi_ppl.mhgp.diagnostics.prior.sample_prior`): sticks
   :math:`v \sim \mathrm{Beta}(1, \beta)`, :math:`\pi`, ``f`` per component and the log-noise ``g`` at the
   inputs, assignments ``z`` and actions ``a``;
2. **fit** the variational posterior :math:`q(\mathbf v)q(\mathbf f)q(\mathbf g)q(\mathbf Z)` by the package's
   EM with the **hyperparameters held at the values used for simulation** (kernel lengthscales and
   outputscales, :math:`\mu_0`, :math:`\beta`: frozen; only Λ, a variational parameter of ``q(g)``, is
   optimised by the M-step). So SBC tests the variational posterior of the latents given the right
   hyperparameters, not type-II maximum-likelihood estimation of them (whose error would add to, and hide,
   that of ``q``);
3. **draw** ``L`` posterior samples with :func:`~bdi_ppl.mhgp.diagnostics.arviz.to_inference_data` (one chain
   of ``L`` independent draws) and **rank** the true value of each scalar summary among them.

Summaries (:data:`QUANTITIES`; ``p`` ranges over ``points``, each mapped to its nearest input):

* ``pi_1`` = :math:`v_1`, the first stick. *Label-dependent*: with ``β = 1`` the prior is symmetric in the
  two components' labels, so the exact posterior holds both labellings and a unimodal ``q`` one of them;
* ``pi_max`` = :math:`\max_m \pi_m`, the larger weight (label-invariant);
* ``g(s=p)``, the log noise variance at ``p`` (its noise level :math:`e^{g}` has the same rank: ranks are
  invariant under increasing maps);
* ``mean g`` and ``mean exp(g)``, the average log noise variance and noise variance over the ``n`` inputs;
  their draws are from the joint Gaussian ``q(g)`` (the export's ``g`` draws are per-point marginals,
  which lose the correlation an average needs);
* ``f_major(s=p)``, the latent action of the component with the larger weight (label-invariant).

A run folder holds ``config.json`` (an :class:`SBCConfig`), ``reps/rep_<r>.json`` (written as each replication
finishes: ranks, true values, posterior mean and sd per summary, the bound, EM loops, seconds); a rerun with
the same config skips finished replications (resume; more replications extend the run, since replication
``r``'s seeds are ``SeedSequence(seed).spawn(R)[r]`` whatever ``R``). :func:`write_report` adds
``sbc_table.md``, ``sbc_ranks.png``, ``ranks.npz`` and ``summary.json``. ``bdi-ppl sbc`` runs both.

>>> import tempfile
>>> cfg = SBCConfig(n=12, draws=19, max_iter=4, m_steps=3)
>>> folder = tempfile.TemporaryDirectory()
>>> out = run_sbc(cfg, replications=2, out=folder.name, progress=False)
>>> sorted(out.ranks) == sorted(quantity_names(cfg)), int(out.ranks["pi_max"].max()) <= 19
(True, True)
>>> folder.cleanup()
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.distributions import constraints
from tqdm.auto import tqdm

from bdi_ppl.inference.sbc_ranks import RankCheck, check_uniformity, plot_rank_histograms, rank_table, ranks_of
from bdi_ppl.loops.common import check_positive_int
from bdi_ppl.mhgp.hyper import set_param

__all__ = ["SBCConfig", "SBCRun", "quantity_names", "held_model", "simulate", "replicate", "run_sbc", "load_run",
           "tails_table", "write_report"]

_DT = torch.float64
#: ``median |z|`` of a standard normal: ``median(|z|) / MAD_NORMAL`` estimates the sd of ``z`` robustly.
MAD_NORMAL = 0.6744897501960817
#: Notes shown beside a quantity in the table.
NOTES = {"pi_1": "label-dependent", "mean g": "joint q(g)", "mean exp(g)": "joint q(g)"}


def _positive(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number; got {value!r}")
    return float(value)


@dataclass(frozen=True)
class SBCConfig:
    """Settings of an SBC run (everything but the number of replications, so a run can be extended).

    :param n: inputs, evenly spaced on ``[0, s_max]`` (1-D states, 1-D actions).
    :param s_max: the inputs' range (state units).
    :param components: ``M`` (``≥ 2``: the sticks are part of what is calibrated).
    :param draws: ``L`` posterior draws per replication (``L + 1`` divisible by ``bins``).
    :param bins: rank-histogram and chi-square bins.
    :param beta: stick concentration ``β`` (``1``: ``v_1 ~ U(0, 1)``; the thesis's 100 would put almost all
        the weight on the last component and leave the sticks untested).
    :param f_lengthscale, f_outputscale: every component's ``ScaleKernel(RBF)`` for ``f``.
    :param g_lengthscale, g_outputscale: the noise GP's ``ScaleKernel(RBF)``.
    :param mu0: prior mean of ``g`` (log noise variance; default ``log 0.04``: noise sd 0.2).
    :param points: states at which ``g`` and ``f_major`` are ranked (each mapped to its nearest input).
    :param max_iter, m_steps, tol: EM settings of the fit (:class:`~bdi_ppl.mhgp.MHGP`).
    :param seed: root seed.
    """

    n: int = 40
    s_max: float = 3.0
    components: int = 2
    draws: int = 99
    bins: int = 10
    beta: float = 1.0
    f_lengthscale: float = 1.0
    f_outputscale: float = 1.0
    g_lengthscale: float = 1.0
    g_outputscale: float = 1.0
    mu0: float = math.log(0.04)
    points: tuple[float, ...] = (0.5, 1.5, 2.5)
    max_iter: int = 50
    m_steps: int = 20
    tol: float = 1e-7
    seed: int = 0

    def __post_init__(self) -> None:
        check_positive_int("n", self.n, 4)
        check_positive_int("components", self.components, 2)
        check_positive_int("draws", self.draws, 1)
        check_positive_int("bins", self.bins, 2)
        if (self.draws + 1) % self.bins:
            raise ValueError(f"draws + 1 must be divisible by bins = {self.bins}; got draws = {self.draws}")
        for name in ("s_max", "beta", "f_lengthscale", "f_outputscale", "g_lengthscale", "g_outputscale", "tol"):
            _positive(name, getattr(self, name))
        if isinstance(self.mu0, bool) or not isinstance(self.mu0, (int, float)) or not math.isfinite(self.mu0):
            raise ValueError(f"mu0 must be a finite number; got {self.mu0!r}")
        pts = tuple(float(p) for p in self.points)
        if not pts or not all(0.0 <= p <= self.s_max for p in pts):
            raise ValueError(f"points must be a non-empty sequence of states in [0, s_max = {self.s_max}]; "
                             f"got {self.points!r}")
        object.__setattr__(self, "points", pts)
        check_positive_int("max_iter", self.max_iter, 1)
        check_positive_int("m_steps", self.m_steps, 1)
        check_positive_int("seed", self.seed, 0)

    def inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """``(S [n, 1], idx [len(points)])``: the inputs and the index of each point's nearest input."""
        s = np.linspace(0.0, self.s_max, self.n)
        return s[:, None], np.abs(s[None, :] - np.asarray(self.points)[:, None]).argmin(1)


def quantity_names(cfg: SBCConfig) -> list[str]:
    """The ranked summaries, in table order."""
    return (["pi_1", "pi_max"] + [f"g(s={p:g})" for p in cfg.points] + ["mean g", "mean exp(g)"]
            + [f"f_major(s={p:g})" for p in cfg.points])


QUANTITIES = quantity_names(SBCConfig())


def _summaries(cfg: SBCConfig, pi: np.ndarray, f_pts: np.ndarray, g_pts: np.ndarray, g_all: np.ndarray
               ) -> dict[str, np.ndarray]:
    """Each summary per draw: ``pi [K, M]``, ``f_pts [K, M, P]``, ``g_pts [K, P]`` at the points, ``g_all
    [K', N]`` (joint draws of ``g`` at every input; ``K'`` may differ from ``K``)."""
    major = pi.argmax(1)
    f_major = f_pts[np.arange(pi.shape[0]), major]  # [K, P]
    out = {"pi_1": pi[:, 0], "pi_max": pi.max(1)}
    out.update({f"g(s={p:g})": g_pts[:, k] for k, p in enumerate(cfg.points)})
    out["mean g"], out["mean exp(g)"] = g_all.mean(1), np.exp(g_all).mean(1)
    out.update({f"f_major(s={p:g})": f_major[:, k] for k, p in enumerate(cfg.points)})
    return out


# ---------------------------------------------------------------------------------------------- model
def _hold(model, cfg: SBCConfig) -> None:
    """Set the hyperparameters to ``cfg``'s and freeze them (all parameters but Λ)."""
    with torch.no_grad():
        for k in list(model.kernel_f) + [model.kernel_g]:
            g = k is model.kernel_g
            k.base_kernel.lengthscale = cfg.g_lengthscale if g else cfg.f_lengthscale
            k.outputscale = cfg.g_outputscale if g else cfg.f_outputscale
    set_param(model, "mu0", torch.tensor([cfg.mu0], dtype=_DT))
    set_param(model, "beta", torch.tensor(cfg.beta, dtype=_DT), constraints.positive)
    for name, p in model.named_parameters():
        p.requires_grad_(name.startswith("Lambda"))


def held_model(cfg: SBCConfig, A: np.ndarray, seed: int):
    """An :class:`~bdi_ppl.mhgp.MHGP` set up on ``cfg``'s inputs and actions ``A [n, 1]`` with its
    hyperparameters at ``cfg``'s values and frozen (call :func:`~bdi_ppl.mhgp.collapsed.em.run_em` to fit)."""
    from bdi_ppl.mhgp.initialise import init_factors
    from bdi_ppl.mhgp.model import MHGP

    S, _ = cfg.inputs()
    model = MHGP(cfg.components, beta=cfg.beta, seed=seed, max_iter=cfg.max_iter, m_steps=cfg.m_steps, tol=cfg.tol)
    model.setup(S, A)
    _hold(model, cfg)
    init_factors(model, seed)  # q(Z), q(v) at the held β
    return model


def simulate(cfg: SBCConfig, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """One draw of the generative model at ``cfg``'s inputs and hyperparameters (the ArviZ export's prior
    sampler): ``{"pi" [M], "v" [M-1], "f" [M, n, 1], "g" [n, 1], "z" [n], "a" [n, 1]}``."""
    from bdi_ppl.mhgp.diagnostics.prior import sample_prior

    model = held_model(cfg, np.zeros((cfg.n, 1)), seed=0)  # the actions are not read by the prior sampler
    draws, _ = sample_prior(model, [rng], 1, cfg.n)
    return {k: v[0, 0] for k, v in draws.items()}


def _joint_g(post, K: int, rng: np.random.Generator) -> np.ndarray:
    """``[K, n]`` joint draws of ``g`` from ``q(g) = N(g_mean, g_cov)`` (Cholesky, with the smallest working
    jitter)."""
    mean, cov = post.g_mean[:, 0], post.g_cov[0]
    eye, delta = np.eye(mean.size), 1e-10 * float(np.mean(np.diag(cov)))
    while True:
        try:
            L = np.linalg.cholesky(cov + delta * eye)
            break
        except np.linalg.LinAlgError:
            delta *= 10.0
    return mean[None] + rng.standard_normal((K, mean.size)) @ L.T


def replicate(cfg: SBCConfig, r: int) -> dict:
    """Replication ``r``: simulate, fit with held hyperparameters, draw, rank (module docstring).

    :returns: ``{"r", "ranks", "true", "mean", "sd"}`` (per summary) and ``"elbo"``, ``"em_loops"``,
        ``"seconds"``, ``"true_pi"``, ``"vi_pi"`` (``E_q[π]``).
    """
    from bdi_ppl.mhgp.collapsed.em import run_em
    from bdi_ppl.mhgp.diagnostics.arviz import to_inference_data

    t0 = time.perf_counter()
    sim_ss, fit_ss, draw_ss, rank_ss = np.random.SeedSequence(cfg.seed).spawn(r + 1)[r].spawn(4)
    truth = simulate(cfg, np.random.default_rng(sim_ss))
    model = held_model(cfg, truth["a"], seed=int(fit_ss.generate_state(1)[0]))
    run_em(model)
    L = cfg.draws
    idata = to_inference_data(model, num_samples=L, chains=1, seed=int(draw_ss.generate_state(1)[0]),
                              max_prior_points=2)
    _, idx = cfg.inputs()
    post = idata.posterior
    pi = post["pi"].values[0]
    f_pts = post["f"].values[0][:, :, idx, 0]
    g_pts = post["g"].values[0][:, idx, 0]
    rank_rng = np.random.default_rng(rank_ss)
    g_all = _joint_g(model.posterior(full_cov=True), L, rank_rng)
    draws = _summaries(cfg, pi, f_pts, g_pts, g_all)
    true = _summaries(cfg, truth["pi"][None], truth["f"][None, :, idx, 0], truth["g"][None, idx, 0],
                      truth["g"][None, :, 0])
    out: dict = {"r": r, "ranks": {}, "true": {}, "mean": {}, "sd": {}}
    for name in quantity_names(cfg):
        out["ranks"][name] = int(ranks_of(true[name], draws[name][None], rank_rng)[0])
        out["true"][name] = float(true[name][0])
        out["mean"][name], out["sd"][name] = float(draws[name].mean()), float(draws[name].std())
    out.update(elbo=float(idata.posterior.attrs["elbo"]), em_loops=int(model.n_iter),
               true_pi=truth["pi"].tolist(), vi_pi=pi.mean(0).tolist(), seconds=time.perf_counter() - t0)
    return out


# ---------------------------------------------------------------------------------------------- run folder
@dataclass
class SBCRun:
    """The finished replications of a run folder: ``ranks[q] [R]`` and the per-replication records."""

    config: SBCConfig
    folder: Path
    records: list[dict]
    ranks: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.ranks = {q: np.array([rec["ranks"][q] for rec in self.records], dtype=np.int64)
                      for q in quantity_names(self.config)}

    def z_scores(self, q: str) -> np.ndarray:
        """``(true − posterior mean) / posterior sd`` per replication: its sd is ≈ 1 if the posterior is calibrated
        and Gaussian-like, ``> 1`` if too narrow. The report also gives ``median |z| / 0.674`` (robust to the few
        replications of a wrong partition or label, which dominate the plain sd)."""
        return np.array([(rec["true"][q] - rec["mean"][q]) / max(rec["sd"][q], 1e-300) for rec in self.records])


def _config_json(cfg: SBCConfig) -> dict:
    return {**asdict(cfg), "points": list(cfg.points)}


def _open_folder(cfg: SBCConfig, out: str | Path) -> Path:
    folder = Path(out)
    (folder / "reps").mkdir(parents=True, exist_ok=True)
    path = folder / "config.json"
    want = _config_json(cfg)
    if path.exists():
        have = json.loads(path.read_text())
        diff = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
        if diff:
            raise ValueError(f"out: {folder} holds an SBC run with a different config (keys {diff}); "
                             f"use another --out or the same settings")
    else:
        path.write_text(json.dumps(want, indent=2))
    return folder


def _rep_path(folder: Path, r: int) -> Path:
    return folder / "reps" / f"rep_{r:05d}.json"


def run_sbc(cfg: SBCConfig, replications: int, out: str | Path, progress: bool = True) -> SBCRun:
    """Run replications ``0..replications-1`` into the run folder ``out``, skipping those already there, each
    written as it finishes; a tqdm bar shows progress. Returns the finished ones (:class:`SBCRun`)."""
    R = check_positive_int("replications", replications, 1)
    folder = _open_folder(cfg, out)
    todo = [r for r in range(R) if not _rep_path(folder, r).exists()]
    bar = tqdm(total=R, initial=R - len(todo), disable=not progress, desc="SBC", unit="rep")
    torch_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for r in todo:
            rec = replicate(cfg, r)
            tmp = _rep_path(folder, r).with_suffix(".tmp")
            tmp.write_text(json.dumps(rec))
            os.replace(tmp, _rep_path(folder, r))
            bar.set_postfix(last=f"{rec['seconds']:.1f}s")
            bar.update()
    finally:
        torch.set_num_threads(torch_threads)
        bar.close()
    return load_run(folder, R)


def load_run(out: str | Path, replications: int | None = None) -> SBCRun:
    """The finished replications of a run folder (the first ``replications`` of them, if given)."""
    folder = Path(out)
    if not (folder / "config.json").exists():
        raise FileNotFoundError(f"out: {folder} is not an SBC run folder (no config.json)")
    cfg_d = json.loads((folder / "config.json").read_text())
    cfg = SBCConfig(**{**cfg_d, "points": tuple(cfg_d["points"])})
    paths = sorted((folder / "reps").glob("rep_*.json"))
    records = [json.loads(p.read_text()) for p in paths]
    if replications is not None:
        records = [rec for rec in records if rec["r"] < replications]
    return SBCRun(cfg, folder, records)


def tails_table(run: SBCRun) -> str:
    """Where the extreme ranks come from: per summary, the replications whose rank is ``≤ 1`` (truth below
    all but at most one draw) and ``≥ L − 1`` (above), against the ``2R/(L+1)`` expected of each under
    calibration, with the median true value and median posterior mean in each tail (markdown)."""
    L, R = run.config.draws, len(run.records)
    lines = [f"Extreme ranks (expected {2 * R / (L + 1):.1f} of each under calibration):", "",
             "| quantity | rank ≤ 1 | median truth / VI mean there | rank ≥ L−1 | median truth / VI mean there |",
             "|---|---|---|---|---|"]
    for q, r in run.ranks.items():
        true = np.array([rec["true"][q] for rec in run.records])
        mean = np.array([rec["mean"][q] for rec in run.records])
        cells = []
        for sel in (r <= 1, r >= L - 1):
            where = f"{np.median(true[sel]):.3g} / {np.median(mean[sel]):.3g}" if sel.any() else ""
            cells += [str(int(sel.sum())), where]
        lines.append(f"| {q} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_report(run: SBCRun, figure: str | Path | None = None, alpha: float = 0.01) -> dict[str, RankCheck]:
    """Uniformity checks per summary; writes ``sbc_table.md``, ``sbc_ranks.png`` (or ``figure``),
    ``ranks.npz`` and ``summary.json`` into the run folder. Returns the checks."""
    if len(run.records) < 2:
        raise ValueError(f"out: {run.folder} has {len(run.records)} finished replication(s); at least 2 are needed")
    cfg = run.config
    checks = {q: check_uniformity(run.ranks[q], cfg.draws, bins=cfg.bins, alpha=alpha) for q in run.ranks}
    z = {q: run.z_scores(q) for q in run.ranks}
    z_sd = {q: float(np.std(v)) for q, v in z.items()}
    z_mad = {q: float(np.median(np.abs(v)) / MAD_NORMAL) for q, v in z.items()}
    table = rank_table(checks, notes=NOTES, extra={"sd of z (1)": {q: f"{v:.2f}" for q, v in z_sd.items()},
                                                   "robust sd of z (1)": {q: f"{v:.2f}" for q, v in z_mad.items()}})
    seconds = [rec["seconds"] for rec in run.records]
    head = (f"SBC of MHGP's variational posterior: R = {len(run.records)} replications, L = {cfg.draws} draws, "
            f"n = {cfg.n} inputs on [0, {cfg.s_max:g}], M = {cfg.components}, β = {cfg.beta:g}, hyperparameters "
            f"held at the simulation values; χ²/KS level {alpha:g}, {cfg.bins} bins; "
            f"{np.mean(seconds):.1f} s per replication.\n\n")
    (run.folder / "sbc_table.md").write_text(head + table + "\n\n" + tails_table(run) + "\n")
    fig_path = Path(figure) if figure is not None else run.folder / "sbc_ranks.png"
    plot_rank_histograms(run.ranks, cfg.draws, fig_path, bins=cfg.bins)
    np.savez(run.folder / "ranks.npz", **{q.replace("/", "_"): r for q, r in run.ranks.items()})
    summary = {q: {**c.as_dict(), "z_sd": z_sd[q], "z_robust_sd": z_mad[q]} for q, c in checks.items()}
    (run.folder / "summary.json").write_text(json.dumps(summary, indent=2))
    return checks
