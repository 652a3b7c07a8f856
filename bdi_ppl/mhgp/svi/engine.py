r"""The SVI engine of :class:`~bdi_ppl.mhgp.MHGP`: stochastic variational inference on minibatches of points (or of
whole demonstrations) against the bound of :mod:`~bdi_ppl.mhgp.svi.bound`, in the sparse family of
:mod:`~bdi_ppl.mhgp.svi.family`. Its cost per epoch is linear in ``N`` (``O(N M P²)`` for ``P`` inducing inputs
per GP), so it fits data the collapsed engine cannot reach.

Each step, on a batch of ``B`` of the ``U`` units (points, or demonstrations with ``groups``):

1. the batch's marginals of q(f) and q(g) and its expected log-likelihoods :math:`\ell_{nm}` (closed form);
2. the batch's q(Z) in closed form, :math:`r_{um} = \mathrm{softmax}_m(\mathbb E\log\pi_m + \ell_{um})` (B.8)–(B.10);
3. an Adam step on the hyperparameters Ω (kernels, :math:`\mu_0`, :math:`\beta`, the homoscedastic noise; MAP
   values for ``PyroSample`` priors) and on q(u) of the noise GP, along the gradient of the unbiased minibatch
   estimate of the bound (``U/B`` times the batch's log-sum-exp terms, minus the exact KL terms);
4. natural-gradient steps of size :math:`\rho_t` on each component's q(u) and on q(v): the conjugate optimum for
   the batch repeated ``U/B`` times (:func:`~bdi_ppl.mhgp.svi.family.conjugate_update`, and (B.12)–(B.14) on
   the batch's counts), blended with the current natural parameters (Hoffman et al. 2013).

The bound's running average over each epoch decides when to stop (relative change below ``tol`` after
``min_epochs``). After the last epoch one pass over all the data sets q(Z) at every point (``state_.r``) and the
exact bound. Inducing inputs are training inputs, ``num_inducing`` per GP, evenly spaced along the rows where the
starting q(Z) puts each component (the subsample start's predictive q(Z), or C.2.1's k-means start), and along all
rows for the noise GP; they stay fixed.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from bdi_ppl.checks import check_bool, check_int, check_number
from bdi_ppl.mhgp.collapsed.cavi import update_sticks
from bdi_ppl.mhgp.collapsed.terms import expected_log_pi
from bdi_ppl.mhgp.hyper import hyper_guide, hyper_values, threads, torch_threads
from bdi_ppl.mhgp.initialise import setup
from bdi_ppl.mhgp.predict import predictive_loglik
from bdi_ppl.mhgp.settings import evenly_spaced
from bdi_ppl.mhgp.starts import prefix_mismatch
from bdi_ppl.mhgp.svi.bound import SparseState, batch_terms, kl_terms, minibatch_bound, unit_loglik, unit_rows
from bdi_ppl.mhgp.svi.family import SparseGP, conjugate_update, inducing_chol

__all__ = ["SVIEngine"]


def _evenly(rows: torch.Tensor, k: int) -> torch.Tensor:
    """``k`` evenly spaced entries of ``rows`` (all of them when there are fewer; :func:`evenly_spaced`)."""
    return rows[torch.as_tensor(evenly_spaced(rows.numel(), k))]


def _copy_hyperparameters(model, other) -> None:
    """Every parameter of ``other`` but Λ (whose rows are ``other``'s data), bit for bit (kernels, μ0, the noise,
    β), and its hyper-guide's MAP values."""
    values = {k: v.detach().clone() for k, v in other.state_dict().items() if not k.startswith("Lambda")}
    missing = [k for k in model.state_dict() if k not in values and not k.startswith("Lambda")]
    if missing:
        raise ValueError(f"the model to start from has other parameters than this one: {missing}")
    model.load_state_dict(values, strict=False)
    guide, other_guide = hyper_guide(model), hyper_guide(other)
    if guide is not None and other_guide is not None:
        guide.load_state_dict(copy.deepcopy(other_guide.state_dict()))


@dataclass
class SVIEngine:
    """Stochastic variational inference for :class:`~bdi_ppl.mhgp.MHGP` (see the module docstring):
    ``MHGP(..., engine=SVIEngine(batch_size=1024))``.

    :param batch_size: points per minibatch (with ``groups``: whole demonstrations, as many as hold about this many
        points, at least one).
    :param num_inducing: inducing inputs per GP (each component's f and the noise g).
    :param max_epochs: passes over the data at most.
    :param min_epochs: passes before the stopping rule may stop.
    :param tol: stop when the epoch's mean bound estimate changes by less than ``tol`` (relative).
    :param lr: Adam's learning rate on the hyperparameters and the noise GP's q(u).
    :param rho_min: the natural-gradient step is :math:`\\rho_t = \\max(\\rho_{min}, (1 + t)^{-\\kappa})` at step ``t``.
    :param kappa: see ``rho_min``.
    :param start_points: where the fit starts: the hyperparameters and q(Z) of the model's own collapsed
        configuration fitted on this many evenly spaced rows (its warm start and selection settings; the predictive
        q(Z) of every row, (4.31), (4.32)), then each component's q(u) at its closed-form optimum; ``None``: C.2.1's
        initialisation and q(u) at the prior.
    :param learn_hyperparameters: ``False`` holds Ω at its start (e.g. at a collapsed fit's values: the start with
        ``start_points >= N`` is that fit) and optimises only the variational factors.
    :param progress: show a tqdm bar over epochs.
    """

    batch_size: int = 1024
    num_inducing: int = 256
    max_epochs: int = 200
    min_epochs: int = 5
    tol: float = 1e-4
    lr: float = 0.02
    rho_min: float = 0.05
    kappa: float = 0.6
    start_points: int | None = 500
    learn_hyperparameters: bool = True
    progress: bool = False

    def __post_init__(self) -> None:
        self.batch_size = check_int("batch_size", self.batch_size, 1)
        self.num_inducing = check_int("num_inducing", self.num_inducing, 1)
        self.max_epochs = check_int("max_epochs", self.max_epochs, 1)
        self.min_epochs = check_int("min_epochs", self.min_epochs, 1)
        for name in ("tol", "lr", "kappa"):
            setattr(self, name, check_number(name, getattr(self, name), low=0.0, low_open=True))
        self.rho_min = check_number("rho_min", self.rho_min, low=0.0, low_open=True, high=1.0)
        if self.start_points is not None:
            self.start_points = check_int("start_points", self.start_points, 2)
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
            q = self._start(model, init_from)
            params = self._adam_parameters(model, q)
            opt = torch.optim.Adam(params, lr=self.lr) if params else None
            t1 = time.perf_counter()
            history = self._epochs(model, q, opt)
            t2 = time.perf_counter()
            self._finish(model, q, history)
        #: seconds of the last fit's start, its epochs and the final pass over the data (benchmarks read them)
        self.timings = {"start_s": t1 - t0, "epochs_s": t2 - t1, "finish_s": time.perf_counter() - t2,
                        "epochs": len(history)}
        return model

    def _start(self, model, init_from) -> SparseState:
        st = model.state_
        if init_from is not None:
            return self._continue(model, init_from)
        r, mean_g = st.r, None
        if self.start_points is not None:
            r, mean_g = self._subsample_start(model)
        D, M, P = st.A.shape[1], model.num_components, self.num_inducing
        label = r.argmax(1)
        everyone = torch.arange(st.num_points)
        f = []
        for m in range(M):
            rows = torch.nonzero(label == m).squeeze(-1)
            rows = rows if rows.numel() >= min(P, 8) else everyone
            f.append(SparseGP.prior(st.S[_evenly(rows, P)], D))
        g = None
        if model.heteroscedastic:
            g = SparseGP.prior(st.S[_evenly(everyone, P)], D)
            g.prec_tril = g.prec_tril * 10.0  # q(g) near its mean at the start, not the prior's spread
            if mean_g is not None:
                with torch.no_grad(), hyper_values(model):
                    L = inducing_chol(model.kernel_g, g.Z)
                    target = (mean_g[_evenly(everyone, P)] - model.mu0).T  # [D, P]
                    g.mean = torch.linalg.solve_triangular(L, target[..., None], upper=False)[..., 0]
        beta_a, beta_b = st.beta_a.clone(), st.beta_b.clone()
        if mean_g is not None and M > 1:
            with torch.no_grad(), hyper_values(model):
                beta_a, beta_b = update_sticks(r, model.beta.detach(), st.z_weights)
        q = SparseState(f=f, g=g, beta_a=beta_a, beta_b=beta_b)
        if mean_g is not None:
            self._conjugate_start(model, q, r)
        return q

    def _subsample_start(self, model) -> tuple[torch.Tensor, torch.Tensor]:
        """Fit the model's own collapsed configuration (its starts, selection settings) on ``start_points`` evenly
        spaced rows, take its hyperparameters, and return q(Z) of every row under its predictive ((4.31), (4.32);
        per group with groups) and its predicted log-noise ``μ_g*`` at every row ``[N, D]``."""
        st = model.state_
        sub = copy.deepcopy(model)
        sub.engine, sub.max_points, sub.state_ = None, self.start_points, None
        sub.fit(st.S.numpy(), st.A.numpy(), groups=None if st.groups is None else st.groups.numpy())
        _copy_hyperparameters(model, sub)
        pred = sub.predictor()
        X, Y = st.S.numpy(), st.A.numpy()
        ll, gm = [], []
        for i in range(0, X.shape[0], 4096):
            mean, c2 = pred.components(X[i:i + 4096])
            g_mean, g_var = pred.disturbance(X[i:i + 4096])
            ll.append(predictive_loglik(mean, c2 + np.exp(g_mean + 0.5 * g_var)[None], Y[i:i + 4096]).T)
            gm.append(g_mean)
        ll = torch.as_tensor(np.concatenate(ll))
        if st.groups is not None:
            ll = unit_loglik(ll, st.groups, st.num_groups)
        logits = expected_log_pi(sub.state_.beta_a, sub.state_.beta_b) + ll
        r = torch.softmax(logits, dim=1)
        return (r if st.groups is None else r[st.groups]), torch.as_tensor(np.concatenate(gm))

    def _conjugate_start(self, model, q: SparseState, r: torch.Tensor, rows: int = 8192) -> None:
        """Each component's q(u) at the closed-form optimum for ``r`` and the starting q(g) on (up to ``rows``
        evenly spaced) rows, weighted to stand for all ``N``."""
        st = model.state_
        idx = _evenly(torch.arange(st.num_points), rows)
        with torch.no_grad(), hyper_values(model):
            t = batch_terms(model, q, st.S[idx], st.A[idx])
            for m, parts in enumerate(t.parts_f):
                q.f[m] = conjugate_update(q.f[m], parts.A, r[idx, m:m + 1] * t.e_inv, st.A[idx],
                                          st.num_points / idx.numel(), 1.0)

    def _continue(self, model, prev) -> SparseState:
        """Start from a fitted MHGP (``init_from``): its hyperparameters and its q(u), q(v)."""
        if not isinstance(prev, type(model)) or prev.state_ is None or prev.state_.sparse is None:
            raise ValueError("init_from must be an MHGP fitted by the SVI engine")
        if (prev.num_components, prev.heteroscedastic) != (model.num_components, model.heteroscedastic):
            raise ValueError("init_from must have the same num_components and heteroscedastic as this model")
        st = model.state_
        reason = prefix_mismatch(prev, st.S.numpy(), st.A.numpy(), None if st.groups is None else st.groups.numpy())
        if reason is not None:
            raise ValueError(reason)
        _copy_hyperparameters(model, prev)
        old = prev.state_.sparse
        return SparseState(f=[copy.deepcopy(qf.detach()) for qf in old.f],
                           g=None if old.g is None else copy.deepcopy(old.g.detach()),
                           beta_a=old.beta_a.clone(), beta_b=old.beta_b.clone())

    def _adam_parameters(self, model, q: SparseState) -> list[torch.Tensor]:
        """Ω (every module parameter but the collapsed engine's Λ, plus the hyper-guide's; unless
        ``learn_hyperparameters=False``) and the noise GP's q(u)."""
        params = []
        if self.learn_hyperparameters:
            params = [p for name, p in model.named_parameters() if p.requires_grad and not name.startswith("Lambda")]
            guide = hyper_guide(model)
            if guide is not None:
                params += list(guide.parameters())
        if q.g is not None:
            # the noise GP's q(u) by gradient: its mean and its precision's Cholesky factor (log diagonal)
            R = q.g.prec_tril
            q.g_raw_offdiag = torch.tril(R, -1).clone().requires_grad_(True)
            q.g_raw_logdiag = torch.log(torch.diagonal(R, dim1=-2, dim2=-1)).clone().requires_grad_(True)
            q.g.mean = q.g.mean.clone().requires_grad_(True)
            params += [q.g.mean, q.g_raw_offdiag, q.g_raw_logdiag]
        return params

    @staticmethod
    def _g_tril(q: SparseState) -> None:
        if q.g is not None:
            q.g.prec_tril = torch.tril(q.g_raw_offdiag, -1) + torch.diag_embed(torch.exp(q.g_raw_logdiag))

    def _units(self, model) -> tuple[int, int]:
        st = model.state_
        U = st.num_points if st.groups is None else st.num_groups
        per_batch = max(1, min(U, round(self.batch_size * U / st.num_points)))
        return U, per_batch

    def _epochs(self, model, q: SparseState, opt: torch.optim.Optimizer | None) -> list[float]:
        U, B = self._units(model)
        gen = torch.Generator().manual_seed(0 if model.seed is None else int(model.seed))
        history: list[float] = []
        step = 0
        bar = tqdm(range(self.max_epochs), disable=not self.progress, desc="MHGP SVI", leave=False)
        for epoch in bar:
            order = torch.randperm(U, generator=gen)
            values = []
            for start in range(0, U, B):
                units = order[start:start + B]
                rho = max(self.rho_min, (1.0 + step) ** -self.kappa)
                values.append(self._step(model, q, opt, units, U, rho))
                step += 1
            history.append(float(np.mean(values)))
            bar.set_postfix(elbo=f"{history[-1]:.5g}")
            if epoch + 1 >= self.min_epochs and len(history) > 1 \
                    and abs(history[-1] - history[-2]) <= self.tol * abs(history[-2]):
                break
        bar.close()
        return history

    def _step(self, model, q: SparseState, opt, units: torch.Tensor, U: int, rho: float) -> float:
        st = model.state_
        scale = U / units.numel()
        if opt is not None:
            opt.zero_grad()
        with hyper_values(model), torch.set_grad_enabled(opt is not None):
            self._g_tril(q)
            value, resp, t = minibatch_bound(model, q, st.S, st.A, st.groups, units, U)
            beta = model.beta.detach()  # the prior's β this step (its MAP value under a prior)
            if opt is not None:
                (-value).backward()
        if opt is not None:
            opt.step()
        with torch.no_grad():
            rows, pos = unit_rows(st.groups, units)
            r_rows = (resp if pos is None else resp[pos]).detach()
            e_inv, Y = t.e_inv.detach(), st.A[rows]
            for m, parts in enumerate(t.parts_f):
                q.f[m] = conjugate_update(q.f[m], parts.A.detach(), r_rows[:, m:m + 1] * e_inv, Y, scale, rho)
            if model.num_components > 1:  # (B.12)-(B.14) on the batch's counts, weighted to stand for all units
                a_hat, b_hat = update_sticks(resp.detach() * scale, beta)
                q.beta_a = (1 - rho) * q.beta_a + rho * a_hat
                q.beta_b = (1 - rho) * q.beta_b + rho * b_hat
        return float(value.detach())

    # ------------------------------------------------------------------ after the last epoch
    @staticmethod
    def _finish(model, q: SparseState, history: list[float]) -> None:
        """Detach the factors, set q(Z) at every point and the sticks, record the fit."""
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
        st.start_names, st.restart_bounds = ["svi"], []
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
