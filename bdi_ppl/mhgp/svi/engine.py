r"""The SVI engine of :class:`~bdi_ppl.mhgp.MHGP`: stochastic variational inference on minibatches of points (or of
whole demonstrations) against the bound of :mod:`~bdi_ppl.mhgp.svi.bound`, in the sparse family of
:mod:`~bdi_ppl.mhgp.svi.family`. Its cost per epoch is linear in ``N`` (``O(N M P²)`` for ``P`` inducing inputs
per GP), so it fits data the collapsed engine cannot reach.

The data are split once into a fixed, seeded partition of ``K`` batches of units (points, or whole demonstrations
with ``groups``), visited in a new random order every epoch. Each step, on one batch:

1. the batch's marginals of q(f) and q(g) and its expected log-likelihoods :math:`\ell_{nm}` (closed form);
2. the batch's q(Z) in closed form, :math:`r_{um} = \mathrm{softmax}_m(\mathbb E\log\pi_m + \ell_{um})` (B.8)–(B.10);
3. an Adam step on the hyperparameters Ω (kernels, :math:`\mu_0`, :math:`\beta`, the homoscedastic noise; MAP
   values for ``PyroSample`` priors) along the gradient of the unbiased estimate of the bound (``K`` times the
   batch's log-sum-exp terms, minus the exact KL terms);
4. memoized natural-gradient updates (Hughes & Sudderth 2013): the batch's conjugate statistics for each
   component's q(u) (:func:`~bdi_ppl.mhgp.svi.family.conjugate_stats`), its noise sites for q(u) of g
   (conjugate-computation VI, :func:`~bdi_ppl.mhgp.svi.family.noise_sites`) and its q(Z) counts replace the ones
   it left at its last visit, and every q(u) and q(v) moves to the optimum for the sum over all batches
   ((B.2)–(B.4) and (B.12)–(B.14) in this family). No step size: a q(u) reflects every batch at all times, so a
   component whose demonstrations are not in the current batch keeps them.

The bound's running average over each epoch decides when to stop (relative change below ``tol`` after
``min_epochs``). After the last epoch one pass over all the data sets q(Z) at every point (``state_.r``) and the
exact bound. Inducing inputs are training inputs, ``num_inducing`` per GP, evenly spaced along the rows where the
starting q(Z) puts each component, and along all rows for the noise GP; they stay fixed. The memo holds
``K · M · D · P²`` numbers (about 530 MB at N = 100,000, batches of 1,024, M = 5, D = 2, P = 256).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from bdi_ppl.checks import check_bool, check_choice, check_int, check_number
from bdi_ppl.mhgp.collapsed.terms import expected_log_pi
from bdi_ppl.mhgp.hyper import hyper_guide, hyper_values, threads, torch_threads
from bdi_ppl.mhgp.initialise import setup
from bdi_ppl.mhgp.svi.bound import SparseState, batch_terms, kl_terms, minibatch_bound, unit_loglik, unit_rows
from bdi_ppl.mhgp.svi.memo import Memo
from bdi_ppl.mhgp.svi.start import start_factors, subsample

__all__ = ["SVIEngine"]


@dataclass
class SVIEngine:
    """Stochastic variational inference for :class:`~bdi_ppl.mhgp.MHGP` (see the module docstring):
    ``MHGP(..., engine=SVIEngine(batch_size=1024))``.

    :param batch_size: points per minibatch (with ``groups``: whole demonstrations, as many as hold about this many
        points, at least one). The batches are a fixed, seeded partition of the data, visited in a new random order
        every epoch.
    :param num_inducing: inducing inputs per GP (each component's f and the noise g).
    :param max_epochs: passes over the data at most.
    :param min_epochs: passes before the stopping rule may stop.
    :param tol: stop when the epoch's mean bound estimate changes by less than ``tol`` (relative).
    :param lr: Adam's learning rate on the hyperparameters (and on the noise GP's q(u) with
        ``noise_update="adam"``).
    :param start: where the fit starts, from a collapsed fit on a subsample of ``start_points`` rows (whole
        demonstrations with ``groups``, as many evenly spaced ones as hold ``start_points`` rows; else evenly spaced
        rows): ``"warm"`` (default): the model's warm start (its uni-modal model, the best of its
        ``warm_lengthscales``) gives every component's kernel and the noise GP, and q(Z) starts from the model's
        ``init`` rule (C.2.1) on all the data, as the collapsed engine's warm start does; ``"mixture"``: the model's
        own collapsed configuration (all its components) gives the hyperparameters, and q(Z) of every row is its
        predictive ((4.31), (4.32)). Then each component's q(u) is at its closed-form optimum for that q(Z).
    :param start_points: the subsample's rows; ``None``: no subsample: C.2.1's initialisation.
    :param noise_update: how q(u) of the noise GP moves: ``"cvi"`` (default): natural-gradient (conjugate-
        computation) site updates, memoized per batch like the components' (:func:`~bdi_ppl.mhgp.svi.family.
        noise_sites`); ``"adam"``: Adam on its mean and precision factor, with the hyperparameters.
    :param noise_step: with ``"cvi"``, how far a revisited batch's noise sites move to their new values (1: all the
        way; smaller damps).
    :param prune_tol: evaluate each unit only under the components that held more than this share of it at its
        last visit (q(Z) held at zero elsewhere, so the bound stays a bound); every ``prune_refresh``-th epoch
        evaluates all of them again; ``None``: every component always. On the κ* demonstrations (10,863 points) it
        took a fit from 63 s to 46 s on an idle machine (bound 40,761 and 40,687).
    :param prune_refresh: see ``prune_tol``.
    :param fixed_epochs: the first epochs hold Ω at the start and update only the variational factors (as the
        collapsed engine's first E-step does before its first M-step); the stopping rule waits ``min_epochs`` after
        them. Measured (``benchmarks/mhgp_heldout.py``, ``wall_complex`` κ* demonstrations, N = 2,681): with 0 the
        fit merges the demonstrations into fewer components and its held-out density is 0.13 nats per point below
        the collapsed fit's; with 2, 0.022; with 5, 0.005. At N = 10,863 the bound reaches its plateau in three.
    :param learn_hyperparameters: ``False`` holds Ω at its start (e.g. at a collapsed fit's values: the start with
        ``start="mixture"`` and ``start_points >= N`` is that fit) and optimises only the variational factors.
    :param progress: show a tqdm bar over epochs.
    """

    batch_size: int = 1024
    num_inducing: int = 256
    max_epochs: int = 200
    min_epochs: int = 5
    tol: float = 1e-3
    lr: float = 0.05
    start: str = "warm"
    start_points: int | None = 500
    noise_update: str = "cvi"
    noise_step: float = 1.0
    prune_tol: float | None = 1e-6
    prune_refresh: int = 5
    fixed_epochs: int = 3
    learn_hyperparameters: bool = True
    progress: bool = False

    def __post_init__(self) -> None:
        self.batch_size = check_int("batch_size", self.batch_size, 1)
        self.num_inducing = check_int("num_inducing", self.num_inducing, 1)
        self.max_epochs = check_int("max_epochs", self.max_epochs, 1)
        self.min_epochs = check_int("min_epochs", self.min_epochs, 1)
        for name in ("tol", "lr"):
            setattr(self, name, check_number(name, getattr(self, name), low=0.0, low_open=True))
        self.start = check_choice("start", self.start, ("warm", "mixture"))
        if self.start_points is not None:
            self.start_points = check_int("start_points", self.start_points, 2)
        self.noise_update = check_choice("noise_update", self.noise_update, ("cvi", "adam"))
        self.noise_step = check_number("noise_step", self.noise_step, low=0.0, low_open=True, high=1.0)
        if self.prune_tol is not None:
            self.prune_tol = check_number("prune_tol", self.prune_tol, low=0.0, low_open=True, high=1.0,
                                          high_open=True)
        self.prune_refresh = check_int("prune_refresh", self.prune_refresh, 1)
        self.fixed_epochs = check_int("fixed_epochs", self.fixed_epochs, 0)
        self.learn_hyperparameters = check_bool("learn_hyperparameters", self.learn_hyperparameters)

    # ------------------------------------------------------------------ the fit
    def fit(self, model, S: np.ndarray, A: np.ndarray, groups: np.ndarray | None = None, init_from=None):
        """Fit ``model`` to ``(S, A)`` (one assignment per group with ``groups``); ``init_from`` a fitted MHGP on the
        first rows (Algorithm 4's previous iteration): start from its hyperparameters and q(u). Fills
        ``model.state_`` (with ``state_.sparse``) and returns ``model``."""
        setup(model, S, A, groups, pivots=False)
        st = model.state_
        if self.num_inducing > st.num_points:
            raise ValueError(f"num_inducing must be at most the number of points ({st.num_points}); got "
                             f"{self.num_inducing}")
        with torch_threads(threads(model)):
            t0 = time.perf_counter()
            q, r = self._start(model, init_from)
            params = self._adam_parameters(model, q)
            opt = torch.optim.Adam(params, lr=self.lr) if params else None
            batches = self._partition(model)
            memo = self._memo(model, q, batches, r)
            t1 = time.perf_counter()
            history = self._epochs(model, q, opt, batches, memo)
            t2 = time.perf_counter()
            self._finish(model, q, history, "continued" if init_from is not None else self.start)
        #: seconds of the last fit's start, its epochs and the final pass over the data (benchmarks read them)
        self.timings = {"start_s": t1 - t0, "epochs_s": t2 - t1, "finish_s": time.perf_counter() - t2,
                        "epochs": len(history)}
        return model

    def _start(self, model, init_from) -> tuple[SparseState, torch.Tensor | None]:
        return start_factors(self, model, init_from)

    def _subsample(self, model) -> torch.Tensor:
        return subsample(self, model)

    def _adam_parameters(self, model, q: SparseState) -> list[torch.Tensor]:
        """Ω (every module parameter but the collapsed engine's Λ, plus the hyper-guide's; unless
        ``learn_hyperparameters=False``) and the noise GP's q(u)."""
        params = []
        if self.learn_hyperparameters:
            params = [p for name, p in model.named_parameters() if p.requires_grad and not name.startswith("Lambda")]
            guide = hyper_guide(model)
            if guide is not None:
                params += list(guide.parameters())
        if q.g is not None and not self._cvi(model):
            # the noise GP's q(u) by gradient: its mean and its precision's Cholesky factor (log diagonal)
            R = q.g.prec_tril
            q.g_raw_offdiag = torch.tril(R, -1).clone().requires_grad_(True)
            q.g_raw_logdiag = torch.log(torch.diagonal(R, dim1=-2, dim2=-1)).clone().requires_grad_(True)
            q.g.mean = q.g.mean.clone().requires_grad_(True)
            params += [q.g.mean, q.g_raw_offdiag, q.g_raw_logdiag]
        return params

    @staticmethod
    def _g_tril(q: SparseState) -> None:
        if q.g is not None and hasattr(q, "g_raw_offdiag"):
            q.g.prec_tril = torch.tril(q.g_raw_offdiag, -1) + torch.diag_embed(torch.exp(q.g_raw_logdiag))

    def _partition(self, model) -> list[torch.Tensor]:
        """A fixed, seeded partition of the units (points, or groups) into ``K = ⌈U / b⌉`` batches of ``b`` units
        (``b`` units hold about ``batch_size`` points; sizes differ by at most one)."""
        st = model.state_
        U = st.num_units
        per_batch = max(1, min(U, round(self.batch_size * U / st.num_points)))
        gen = torch.Generator().manual_seed(0 if model.seed is None else int(model.seed))
        return list(torch.tensor_split(torch.randperm(U, generator=gen), -(-U // per_batch)))

    def _memo(self, model, q: SparseState, batches: list[torch.Tensor], r: torch.Tensor | None) -> Memo:
        """Each batch's conjugate statistics at the start (``r``: the starting q(Z); ``None``: q(Z) from the
        current factors), and q(u) of every component and q(v) at the optimum for all of them."""
        st = model.state_
        memo = Memo(batches=batches, resp=torch.zeros(st.num_units, model.num_components, dtype=st.S.dtype),
                    g_step=self.noise_step)
        with torch.no_grad(), hyper_values(model):
            for units in batches:
                rows, pos = unit_rows(st.groups, units)
                active = None if r is None or self.prune_tol is None else r[rows] > self.prune_tol
                t = batch_terms(model, q, st.S[rows], st.A[rows], active)
                if r is None:
                    logits = expected_log_pi(q.beta_a, q.beta_b) + unit_loglik(t.ell, pos, units.numel())
                    resp = torch.softmax(logits, dim=1)
                    r_rows = resp if pos is None else resp[pos]
                else:
                    r_rows = r[rows]
                    resp = r_rows if pos is None else torch.zeros(units.numel(), r.shape[1], dtype=r.dtype
                                                                  ).index_copy_(0, pos, r_rows)
                memo.add(t, r_rows, st.A[rows], resp.sum(0))
                memo.resp[units] = resp
            memo.apply(model, q)
            if self._cvi(model):  # the noise sites at the components' new q(u)
                for units in batches:
                    rows, pos = unit_rows(st.groups, units)
                    resp = memo.resp[units]
                    active = None if self.prune_tol is None else resp > self.prune_tol
                    t = batch_terms(model, q, st.S[rows], st.A[rows],
                                    None if active is None or pos is None else active[pos])
                    memo.add_g(model, t, resp if pos is None else resp[pos], st.A[rows])
                memo.apply_g(q)
        return memo

    def _cvi(self, model) -> bool:
        return model.heteroscedastic and self.noise_update == "cvi"

    def _epochs(self, model, q: SparseState, opt: torch.optim.Optimizer | None, batches: list[torch.Tensor],
                memo: Memo) -> list[float]:
        gen = torch.Generator().manual_seed(1 if model.seed is None else int(model.seed) + 1)
        history: list[float] = []
        bar = tqdm(range(self.max_epochs), disable=not self.progress, desc="MHGP SVI", leave=False)
        for epoch in bar:
            prune = self.prune_tol is not None and epoch % self.prune_refresh != 0
            step_opt = opt if epoch >= self.fixed_epochs else None  # the first epochs: the factors alone
            values = [self._step(model, q, step_opt, memo, int(k), prune)
                      for k in torch.randperm(len(batches), generator=gen)]
            history.append(float(np.mean(values)))
            bar.set_postfix(elbo=f"{history[-1]:.5g}")
            if epoch + 1 >= self.min_epochs + self.fixed_epochs and len(history) > 1 \
                    and abs(history[-1] - history[-2]) <= self.tol * abs(history[-2]):
                break
        bar.close()
        return history

    def _step(self, model, q: SparseState, opt, memo: Memo, k: int, prune: bool = False) -> float:
        """One batch: the unbiased bound estimate (its weight: the number of batches) and an Adam step on its
        gradient; then the batch's conjugate statistics replace its last ones and each component's q(u) and q(v)
        move to the optimum for all batches' statistics (memoized, Hughes & Sudderth 2013)."""
        st = model.state_
        units = memo.batches[k]
        if opt is not None:
            opt.zero_grad()
        with hyper_values(model), torch.set_grad_enabled(opt is not None):
            self._g_tril(q)
            active = None
            if prune:  # the components that held more than prune_tol of each unit at its last visit
                last = memo.resp[units]
                active = (last > self.prune_tol) | (last == last.max(1, keepdim=True).values)
            value, resp, t = minibatch_bound(model, q, st.S, st.A, st.groups, units, st.num_units,
                                             scale=len(memo.batches), active=active)
            if opt is not None:
                (-value).backward()
        if opt is not None:
            opt.step()
        with torch.no_grad(), hyper_values(model):
            rows, pos = unit_rows(st.groups, units)
            r_rows = (resp if pos is None else resp[pos]).detach()
            memo.replace(k, t, r_rows, st.A[rows], resp.detach().sum(0))
            memo.resp[units] = resp.detach()
            if self._cvi(model):
                memo.replace_g(model, k, t, r_rows, st.A[rows])
            memo.apply(model, q)
            if self._cvi(model):
                memo.apply_g(q)
        return float(value.detach())

    # ------------------------------------------------------------------ after the last epoch
    @staticmethod
    def _finish(model, q: SparseState, history: list[float], start: str) -> None:
        """Detach the factors, set q(Z) at every point and the sticks, record the fit (``start``: where it started,
        ``model.start_names``: ``"warm"``, ``"mixture"`` or ``"continued"``)."""
        st = model.state_
        with torch.no_grad():
            SVIEngine._g_tril(q)
            if q.g is not None:
                q.g = q.g.detach()
            for attr in ("g_raw_offdiag", "g_raw_logdiag"):
                q.__dict__.pop(attr, None)
        st.sparse = q
        st.r = responsibilities(model)
        st.beta_a, st.beta_b = q.beta_a.clone(), q.beta_b.clone()
        st.history = history
        st.n_iter = len(history)
        st.start_names, st.restart_bounds = [start], []
        model._predictor = None


def _unit_logliks(model, chunk: int = 8192) -> torch.Tensor:
    r"""``[U, M]`` :math:`\ell` of every unit (point, or group summed over its rows) under the fitted sparse factors
    (call inside ``hyper_values``), in chunks of ``chunk`` rows."""
    st, q = model.state_, model.state_.sparse
    ell = torch.cat([batch_terms(model, q, st.S[i:i + chunk], st.A[i:i + chunk]).ell
                     for i in range(0, st.num_points, chunk)])
    return ell if st.groups is None else unit_loglik(ell, st.groups, st.num_groups)


def responsibilities(model) -> torch.Tensor:
    """``[N, M]`` q(Z) at every training point under the fitted sparse factors (one row per group's points equal)."""
    st, q = model.state_, model.state_.sparse
    with torch.no_grad(), hyper_values(model):
        r = torch.softmax(expected_log_pi(q.beta_a, q.beta_b) + _unit_logliks(model), dim=1)
    return r if st.groups is None else r[st.groups]


def full_bound(model) -> float:
    """The bound of :mod:`~bdi_ppl.mhgp.svi.bound` on all the data (q(Z) at its optimum), exactly."""
    q = model.state_.sparse
    with torch.no_grad(), hyper_values(model):
        data = torch.logsumexp(expected_log_pi(q.beta_a, q.beta_b) + _unit_logliks(model), dim=1).sum()
        return float(data - kl_terms(model, q))
