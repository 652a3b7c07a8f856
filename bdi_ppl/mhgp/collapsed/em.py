r"""The collapsed engine: Algorithm 4's inner loops for :class:`~bdi_ppl.mhgp.MHGP`, variational EM.

.. code-block:: text

    while L(q, Ω') not converged:                      # outer loop, max_iter guard
        while L(q, Ω') not converged:                  # E-step, closed form (B.2)–(B.14)
            q(f) (factors)  →  q(Z)  →  q(v)
        Ω' ← Ω' + m_steps L-BFGS iterations on ThesisELBO   # M-step (or Adam through pyro.infer.SVI)

The E-step first chooses the Nyström pivots (inducing inputs, ``collapsed.lowrank``) for the current
hyperparameters, then reuses the component factors of the bound evaluation of the previous sweep for
the next ``q(Z)`` update (one factorisation per sweep) and prunes responsibilities below ``prune_tol``
(exact for the truncated ``q(Z)``; empty components are skipped). The M-step is safeguarded (an M-step
that would lower the objective is undone), so the bound never decreases across loops except by the
change of pivots at the next E-step (bounded by the low-rank tolerance).

:func:`run_em` is the engine: it takes a model whose ``state_`` :meth:`~bdi_ppl.mhgp.MHGP.setup` made and a list of
starts (:func:`bdi_ppl.mhgp.starts.starts`, or a continued start), and fills the state with the best fit's factors.
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import pyro
import pyro.optim
import torch
from tqdm.auto import tqdm

from bdi_ppl.mhgp.collapsed.bound import BoundValue, ThesisELBO, collapsed_bound
from bdi_ppl.mhgp.collapsed.cavi import expected_sq_residual, update_resp, update_sticks
from bdi_ppl.mhgp.collapsed.grams import grams_f, qg, refresh_pivots
from bdi_ppl.mhgp.hyper import hyper_guide, hyper_values, mark_parameters, threads, torch_threads

__all__ = ["e_step", "m_step", "run_em", "make_engine", "make_svi", "LBFGSEngine", "AdamEngine", "lambda_fixed_point"]


def e_step(model, max_sweeps: int | None = None, tol: float | None = None) -> tuple[BoundValue, int]:
    """Closed-form sweeps ``q(f) → q(Z) → q(v)`` until the bound's relative change is below ``tol``.

    :returns: the bound after the last sweep and the number of sweeps.
    """
    max_sweeps = model.max_e_sweeps if max_sweeps is None else max_sweeps
    tol = model.e_tol if tol is None else tol
    st = model.state_
    A = st.A
    refresh_pivots(model)  # inducing inputs for the current hyperparameters (fixed for the M-step)
    with torch.no_grad(), hyper_values(model):
        Kf = grams_f(model)
        q_g = qg(model)
        beta = model.beta
        zw = st.z_weights
        bv = collapsed_bound(Kf, A, st.r, st.beta_a, st.beta_b, q_g, beta, z_weights=zw)
        sweeps = 0
        for sweeps in range(1, max_sweeps + 1):  # noqa: B007
            old = float(bv.total)
            st.r = update_resp(A, bv.factors, q_g, st.beta_a, st.beta_b, model.prune_tol, st.groups)
            st.beta_a, st.beta_b = update_sticks(st.r, beta, zw)
            bv = collapsed_bound(Kf, A, st.r, st.beta_a, st.beta_b, q_g, beta, z_weights=zw)
            if abs(float(bv.total) - old) <= tol * abs(old):
                break
    return bv, sweeps


def lambda_fixed_point(model, bv: BoundValue, max_halvings: int = 4) -> bool:
    r"""A safeguarded fixed-point step for :math:`\boldsymbol\Lambda` (heteroscedastic only).

    At a stationary point of the bound in :math:`q(\mathbf g)` (with :math:`q(\mathbf f)` fixed),
    both (4.24) and (4.25) hold with

    .. math::

        \lambda_{nd} = \tfrac12\,\mathbb E_q[e^{-g_{nd}}]\sum_m r_{nm}
            \big((a_{nd}-\mu^{(m,d)}_{f,n})^2 + C^{(m,d)}_{nn}\big).

    The step moves :math:`\log\boldsymbol\Lambda` towards that target by ``ρ ∈ {1, ½, ¼, …}`` and is
    kept only if the (collapsed) bound increases, so it never lowers the bound. It speeds up the
    M-step's gradient steps on Λ, which are slow from ``λ = ½``.

    :returns: whether a step was accepted.
    """
    if not model.heteroscedastic or "Lambda" in model._pyro_samples:
        return False
    st = model.state_
    A = st.A
    with torch.no_grad(), hyper_values(model):
        Kf, beta = grams_f(model), model.beta
        q_g = qg(model)
        esr = expected_sq_residual(A, bv.factors)  # [N, M, D]
        target = 0.5 * q_g.e_inv * (st.r[:, :, None] * esr).sum(1)
        log_lam = torch.log(model.Lambda)
        step = torch.log(target.clamp_min(1e-12)) - log_lam
        old = float(bv.total)  # the bound at the current state (same hyperparameters)
        rho = 1.0
        for _ in range(max_halvings + 1):
            lam = torch.exp(log_lam + rho * step)
            value = float(collapsed_bound(Kf, A, st.r, st.beta_a, st.beta_b,
                                          qg(model, Lambda=lam), beta, z_weights=st.z_weights).total)
            if value > old:
                model.Lambda = lam
                return True
            rho *= 0.5
    return False


def m_step_parameters(model) -> list[torch.nn.Parameter]:
    """Ω': the module's trainable parameters plus the hyper-guide's (MAP values of ``PyroSample`` priors)."""
    guide = hyper_guide(model)
    extra = list(guide.parameters()) if guide is not None else []
    return [p for p in model.parameters() if p.requires_grad] + extra


def _loss(model) -> torch.Tensor:
    """The M-step loss, −(bound + log prior of latent hyperparameters), differentiable."""
    with pyro.settings.context(module_local_params=True):
        return ThesisELBO().differentiable_loss(model.model, model.guide)


class LBFGSEngine:
    """The default M-step engine: ``torch.optim.LBFGS`` (strong-Wolfe line search) on
    ``ThesisELBO().differentiable_loss(model.model, model.guide)`` — the pattern Pyro documents for
    optimisers that need a closure, which ``SVI.step`` cannot pass.

    Why not Adam: Adam moves every λ_n by about ``lr`` per step whatever its gradient, and
    ``μ_g = K_g(λ − ½) + μ0`` sums those moves over a kernel row (``≈ N`` entries at the initial
    lengthscale), so Adam's M-steps overshoot and lower the bound. The curvature pairs of L-BFGS capture that
    coupling. The optimiser's memory is reset every M-step (the E-step changes the objective).
    Measured (``benchmarks/mhgp_fit.py`` with and without ``--optimizer adam --m-steps 5``): final bounds
    2 123 vs −7 365 at N = 700, M = 2 and 5 030 vs 798 at N = 1400, M = 10 (the safeguarded Adam M-steps
    are mostly undone).
    """

    def __init__(self, model, lr: float = 1.0) -> None:
        self.model, self.lr = model, lr

    def run(self, steps: int) -> None:
        """``steps`` L-BFGS iterations."""
        opt = torch.optim.LBFGS(m_step_parameters(self.model), lr=self.lr, max_iter=steps, history_size=20,
                                line_search_fn="strong_wolfe")

        def closure():
            opt.zero_grad()
            loss = _loss(self.model)
            loss.backward()
            return loss

        opt.step(closure)


class AdamEngine:
    """``optimizer="adam"``: ``pyro.infer.SVI`` with ``pyro.optim.Adam`` (:func:`make_svi`), warm-started
    across loops."""

    def __init__(self, model) -> None:
        self.model, self.svi = model, make_svi(model)

    def run(self, steps: int) -> None:
        """``steps`` SVI steps."""
        mark_parameters(self.model)
        with pyro.settings.context(module_local_params=True):
            for _ in range(steps):
                self.svi.step()


def make_engine(model) -> LBFGSEngine | AdamEngine:
    """The M-step engine of ``model.optimizer``: :class:`LBFGSEngine` (``"lbfgs"``) or :class:`AdamEngine`."""
    if model.optimizer == "lbfgs":
        return LBFGSEngine(model, lr=1.0 if model.lr is None else model.lr)
    return AdamEngine(model)


def _objective(model) -> float:
    """The M-step objective (bound + log prior of latent hyperparameters) at the current values
    (``nan`` where a factorisation fails, e.g. at an overflowing trial point)."""
    try:
        with torch.no_grad():
            return -float(_loss(model))
    except torch.linalg.LinAlgError:
        return float("nan")


def m_step(model, engine: LBFGSEngine | AdamEngine, steps: int | None = None) -> float:
    """One M-step on Ω' (the factors stay fixed): ``engine.run(steps)`` (L-BFGS iterations or Adam
    steps of :class:`ThesisELBO`). Safeguarded: if the objective ends lower (or not finite), the
    hyperparameters are restored, so the bound never decreases across an M-step. If a trial point makes
    a factorisation fail, the M-step starts again from its initial point with a 10× (then 100×) shorter
    L-BFGS step, and is undone only if those fail too.

    :returns: the objective after the M-step.
    """
    steps = model.m_steps if steps is None else steps
    params = m_step_parameters(model)
    saved = [p.detach().clone() for p in params]

    def restore() -> None:
        with torch.no_grad():
            for p, v in zip(params, saved, strict=True):
                p.copy_(v)

    before = _objective(model)
    base_lr = getattr(engine, "lr", None)
    # a trial point that breaks a factorisation (e.g. a Nyström pivot block that is not positive definite
    # at an extreme lengthscale) aborts the engine: start again from the saved point with a 10× and then a
    # 100× shorter first step, instead of undoing the whole M-step (which stalls EM where it stands)
    for scale in (1.0, 0.1, 0.01) if base_lr is not None else (1.0,):
        if base_lr is not None:
            engine.lr = base_lr * scale
        try:
            engine.run(steps)
            break
        except torch.linalg.LinAlgError:
            restore()
    if base_lr is not None:
        engine.lr = base_lr
    after = _objective(model)
    if not (after >= before):  # also catches NaN
        restore()
        after = before
    return after


def make_svi(model) -> pyro.infer.SVI:
    """The Adam M-step engine (``optimizer="adam"``): ``SVI(model.model, model.guide, Adam(lr), loss=ThesisELBO())``."""
    mark_parameters(model)
    lr = 0.05 if model.lr is None else model.lr
    return pyro.infer.SVI(model.model, model.guide, pyro.optim.Adam({"lr": lr}), loss=ThesisELBO())


def run_em(model, todo: list[tuple[str, Callable[[], None] | None]] | None = None) -> list[float]:
    """Run variational EM on a model after :meth:`MHGP.setup` from each of its starts (``todo``: ``(name, init)``
    pairs; by default ``model.starts()``, :func:`bdi_ppl.mhgp.starts.starts`: ``model.restarts`` initial q(Z), cold
    and/or warm; or a continued start), keeping the best bound; fills ``model.state_.history`` with the bound after
    each loop's E-step and returns it."""
    st = model.state_
    with torch_threads(threads(model)):
        todo = model.starts() if todo is None else todo
        if len(todo) == 1:
            name, init = todo[0]
            if init is not None:
                init()
            st.start_names, st.restart_bounds = [name], []
            return _run_em(model)
        return _run_starts(model, todo)


def _run_starts(model, todo: list[tuple[str, Callable[[], None] | None]]) -> list[float]:
    """One fit per start, each from the same post-``setup`` state; keeps the one with the highest bound
    (``state_.start_names`` and ``state_.restart_bounds`` record each)."""
    guide = hyper_guide(model)
    st = model.state_

    def snapshot():
        return (copy.deepcopy(model.state_dict()), copy.deepcopy(guide.state_dict()) if guide is not None else None,
                st.snapshot())

    def restore(snap):
        state, gstate, factors = snap
        st.restore(factors)
        model.load_state_dict(state)
        if guide is not None:
            guide.load_state_dict(gstate)

    initial, best = snapshot(), None
    st.start_names, st.restart_bounds = [name for name, _ in todo], []
    for k, (_name, init) in enumerate(todo):
        if k:
            restore(initial)
        if init is not None:
            init()
        _run_em(model)
        value = model.elbo()
        st.restart_bounds.append(value)
        if best is None or value > best[0]:
            best = (value, snapshot())
    restore(best[1])
    return st.history


def _run_em(model) -> list[float]:
    st = model.state_
    engine = make_engine(model)
    prev = None
    bar = tqdm(range(model.max_iter), disable=not model.progress, desc="MHGP fit", leave=False)
    for it in bar:
        bv, _sweeps = e_step(model)
        value = float(bv.total)
        st.history.append(value)
        bar.set_postfix(elbo=f"{value:.4g}")
        if prev is not None and abs(value - prev) <= model.tol * abs(prev):
            break
        if it == model.max_iter - 1:  # the fit ends on an E-step: pivots and factors fit the final Ω'
            break
        prev = value
        if model.lambda_fixed_point:
            lambda_fixed_point(model, bv)
        if model.m_steps > 0:
            m_step(model, engine)
    bar.close()
    st.n_iter = len(st.history)
    return st.history
