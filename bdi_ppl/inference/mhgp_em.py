r"""Algorithm 4's inner loops for :class:`~bdi_ppl.models.MHGP`: variational EM.

.. code-block:: text

    while L(q, Ω') not converged:                      # outer loop, max_iter guard
        while L(q, Ω') not converged:                  # E-step, closed form (B.2)–(B.14)
            q(f) (factors)  →  q(Z)  →  q(v)
        Ω' ← Ω' + m_steps L-BFGS iterations on ThesisELBO   # M-step (or Adam through pyro.infer.SVI)

The E-step first chooses the Nyström pivots (inducing inputs, ``mhgp_lowrank``) for the current
hyperparameters, then reuses the component factors of the bound evaluation of the previous sweep for
the next ``q(Z)`` update (one factorisation per sweep) and prunes responsibilities below ``prune_tol``
(exact for the truncated ``q(Z)``; empty components are skipped). The M-step is safeguarded (an M-step
that would lower the objective is undone), so the bound never decreases across loops except by the
change of pivots at the next E-step (bounded by the low-rank tolerance).
"""

from __future__ import annotations

import copy
import weakref
from collections.abc import Callable
from contextlib import contextmanager
from functools import partial

import numpy as np
import pyro
import pyro.optim
import torch
from tqdm.auto import tqdm

from bdi_ppl.inference.mhgp_cavi import expected_sq_residual, update_resp, update_sticks
from bdi_ppl.inference.thesis_elbo import BoundValue, ThesisELBO, collapsed_bound

__all__ = [
    "e_step", "m_step", "run_em", "make_engine", "make_svi", "LBFGSEngine", "AdamEngine", "mark_parameters",
    "torch_threads", "default_threads",
]


def e_step(model, max_sweeps: int | None = None, tol: float | None = None) -> tuple[BoundValue, int]:
    """Closed-form sweeps ``q(f) → q(Z) → q(v)`` until the bound's relative change is below ``tol``.

    :returns: the bound after the last sweep and the number of sweeps.
    """
    max_sweeps = model.max_e_sweeps if max_sweeps is None else max_sweeps
    tol = model.e_tol if tol is None else tol
    A = model._A
    model.refresh_pivots()  # inducing inputs for the current hyperparameters (fixed for the M-step)
    with torch.no_grad(), model._hyper_values():
        Kf = model._grams_f()
        qg = model._qg()
        beta = model.beta
        zw = model._z_weights
        bv = collapsed_bound(Kf, A, model.r, model.beta_a, model.beta_b, qg, beta, z_weights=zw)
        sweeps = 0
        for sweeps in range(1, max_sweeps + 1):  # noqa: B007
            old = float(bv.total)
            model.r = update_resp(A, bv.factors, qg, model.beta_a, model.beta_b, model.prune_tol, model._groups)
            model.beta_a, model.beta_b = update_sticks(model.r, beta, zw)
            bv = collapsed_bound(Kf, A, model.r, model.beta_a, model.beta_b, qg, beta, z_weights=zw)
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
    A = model._A
    with torch.no_grad(), model._hyper_values():
        Kf, beta = model._grams_f(), model.beta
        qg = model._qg()
        esr = expected_sq_residual(A, bv.factors)  # [N, M, D]
        target = 0.5 * qg.e_inv * (model.r[:, :, None] * esr).sum(1)
        log_lam = torch.log(model.Lambda)
        step = torch.log(target.clamp_min(1e-12)) - log_lam
        old = float(bv.total)  # the bound at the current state (same hyperparameters)
        rho = 1.0
        for _ in range(max_halvings + 1):
            lam = torch.exp(log_lam + rho * step)
            value = float(collapsed_bound(Kf, A, model.r, model.beta_a, model.beta_b,
                                          model._qg(Lambda=lam), beta, z_weights=model._z_weights).total)
            if value > old:
                model.Lambda = lam
                return True
            rho *= 0.5
    return False


def m_step_parameters(model) -> list[torch.nn.Parameter]:
    """Ω': the module's trainable parameters plus the hyper-guide's (MAP values of ``PyroSample`` priors)."""
    guide = model.hyper_guide()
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


def mark_parameters(model) -> None:
    """``pyro.infer.SVI`` reads ``site["value"].unconstrained()``; in module-local mode Pyro sets it
    for ``PyroParam`` values but not for plain ``nn.Parameter`` s (the GPyTorch raw kernel
    parameters), which are their own unconstrained value."""
    for p in model.parameters():
        if not hasattr(p, "unconstrained"):
            p.unconstrained = weakref.ref(p)


def make_svi(model) -> pyro.infer.SVI:
    """The Adam M-step engine (``optimizer="adam"``): ``SVI(model.model, model.guide, Adam(lr), loss=ThesisELBO())``."""
    mark_parameters(model)
    lr = 0.05 if model.lr is None else model.lr
    return pyro.infer.SVI(model.model, model.guide, pyro.optim.Adam({"lr": lr}), loss=ThesisELBO())


@contextmanager
def torch_threads(n: int | None):
    """Temporarily use ``n`` intra-op threads (``None``: unchanged). Small LAPACK calls are much
    faster single-threaded, especially on a loaded machine."""
    old = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(old)


def default_threads(N: int) -> int | None:
    """1 thread. Measured on the 2-core benchmark machine: at N = 700 one bound evaluation takes
    0.14 s single-threaded and 1.1 s with 2 OpenMP threads when another process shares the cores
    (and the factorisations are too small to gain much when it does not)."""
    return 1


def run_em(model, todo: list[tuple[str, Callable[[], None] | None]] | None = None) -> list[float]:
    """Run variational EM on a model after :meth:`MHGP.setup` from each of its starts (``todo``, by default
    :func:`starts`: ``model.restarts`` initial q(Z), cold and/or warm), keeping the best bound; fills
    ``model.history`` with the bound after each loop's E-step and returns it."""
    n = model.num_threads if model.num_threads is not None else default_threads(model._S.shape[0])
    with torch_threads(n):
        todo = starts(model) if todo is None else todo
        if len(todo) == 1:
            name, init = todo[0]
            if init is not None:
                init()
            model.start_names, model.restart_bounds = [name], []
            return _run_em(model)
        return _run_starts(model, todo)


def _restart_seed(seed: int | None, k: int) -> int | None:
    """Restart ``k``'s initialisation seed (restart 0 uses ``seed`` itself)."""
    if k == 0 or seed is None:
        return seed
    return int(np.random.SeedSequence([int(seed), k]).generate_state(1)[0])


def starts(model) -> list[tuple[str, Callable[[], None] | None]]:
    """The fits :func:`run_em` compares: ``(name, init)`` with ``init`` run from the state
    :meth:`MHGP.setup` left (``None``: that state itself). ``cold<k>``: the thesis's initialisation with
    restart ``k``'s initial q(Z); ``warm<k>``: :meth:`MHGP.warm_init` with the same q(Z). Which are
    included follows ``model.warm_start`` (``False``: cold, ``True``: warm, ``"best"``: both). A
    single-component model's warm start is the best of its own fits from each ``warm_lengthscales`` factor
    (:meth:`~bdi_ppl.models.mixture_gp_starts.MHGPStarts._unimodal_values`), from which EM goes on."""
    seeds = [_restart_seed(model.seed, k) for k in range(model.restarts)]
    warm = getattr(model, "warm_start", False)
    out: list[tuple[str, Callable[[], None] | None]] = []
    if warm is not True:
        out += [(f"cold{k}", None if k == 0 else partial(model._init_factors, s)) for k, s in enumerate(seeds)]
    if warm:
        out += [(f"warm{k}", partial(model.warm_init, s)) for k, s in enumerate(seeds)]
    return out


def _run_starts(model, todo: list[tuple[str, Callable[[], None] | None]]) -> list[float]:
    """One fit per start, each from the same post-``setup`` state; keeps the one with the highest bound
    (``model.start_names`` and ``model.restart_bounds`` record each)."""
    guide = model.hyper_guide()

    def snapshot():
        return (copy.deepcopy(model.state_dict()), copy.deepcopy(guide.state_dict()) if guide is not None else None,
                model.r, model.beta_a, model.beta_b, list(model.history), model.n_iter, model._piv_f, model._piv_g)

    def restore(snap):
        state, gstate, model.r, model.beta_a, model.beta_b, model.history, model.n_iter, model._piv_f, \
            model._piv_g = snap
        model.load_state_dict(state)
        if guide is not None:
            guide.load_state_dict(gstate)

    initial, best = snapshot(), None
    model.start_names, model.restart_bounds = [name for name, _ in todo], []
    for k, (_name, init) in enumerate(todo):
        if k:
            restore(initial)
        if init is not None:
            init()
        _run_em(model)
        value = model.elbo()
        model.restart_bounds.append(value)
        if best is None or value > best[0]:
            best = (value, snapshot())
    restore(best[1])
    return model.history


def _run_em(model) -> list[float]:
    engine = make_engine(model)
    prev = None
    bar = tqdm(range(model.max_iter), disable=not model.progress, desc="MHGP fit", leave=False)
    for it in bar:
        bv, _sweeps = e_step(model)
        value = float(bv.total)
        model.history.append(value)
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
    model.n_iter = len(model.history)
    return model.history
