r"""NUTS on the generative model of a fitted :class:`~bdi_ppl.mhgp.MHGP`: the reference for its variational
posterior (issue 15, item 2). :func:`nuts_inference_data` returns an ``arviz.InferenceData`` with the variable
names, dims and coords of the variational export (:func:`~bdi_ppl.mhgp.diagnostics.arviz.to_inference_data`).

The model as NUTS sees it, at the training inputs :math:`\mathbf S` (``N`` points), for ``M`` components and
``D`` action dimensions:

.. math::

    v_m \sim \mathrm{Beta}(1, \beta)\ (m < M),\quad
    \pi_m = v_m\textstyle\prod_{j<m}(1 - v_j)                                              \quad (4.15, 4.16)

    \mathbf u^{(m,d)} \sim \mathcal N(\mathbf 0, \mathbf I_N),\quad
    \mathbf f^{(m,d)} = \mathbf L_f^{(m)}\mathbf u^{(m,d)},\qquad
    \mathbf u_g^{(d)} \sim \mathcal N(\mathbf 0, \mathbf I_N),\quad
    \mathbf g_d = \mu_{0d} + \mathbf L_g\mathbf u_g^{(d)}                                  \quad (4.14, 4.17)

    \log p(\mathbf A\mid\mathbf f, \mathbf g, \boldsymbol\pi) = \textstyle\sum_n \log\sum_m \pi_m
    \prod_d\mathcal N\big(a_{nd}\mid f^{(m,d)}_n, e^{g_{nd}}\big)                          \quad (4.18)

with :math:`\mathbf L` the lower Cholesky factor of the Gram plus the model's jitter (``1e-6``, grown ×10 until
it factorises): the GP latents are whitened (non-centred). By default (``precondition=True``) NUTS moves in
:math:`\boldsymbol\varepsilon` with :math:`\mathbf u = \mathbf m_u + \mathbf C_u\boldsymbol\varepsilon`,
:math:`(\mathbf m_u, \mathbf C_u\mathbf C_u^\top)` the VI posterior of :math:`\mathbf u` and the prior
:math:`\mathcal N(\mathbf u\mid\mathbf 0, \mathbf I)` kept (a fixed affine change of coordinates: the same
target, i.e. a dense mass matrix taken from VI, on top of which NUTS still adapts a diagonal one; measured on
the two-branch data, N = 12: 2 chains × 100 steps in 5.7 s; without it one chain of 200 steps took 59 s
(JIT-compiled, diagonal adaptation only), its trees at the depth cap).
The sticks are sampled on Pyro's unconstrained (logit) scale, the sticks are sampled on Pyro's unconstrained
(logit) scale, and the assignments :math:`z_n` are **summed out** of the likelihood (a log-sum-exp per point,
:func:`mixture_loglik`; no discrete site). Homoscedastic models have no ``g`` latent: the noise is the fitted
``noise`` (or, with ``hyper_priors``, a sampled one).

Hyperparameters: by default **fixed at the variational fit's values** (type-II ML, or the MAP under a
``PyroSample`` prior), so NUTS and VI are compared on the latent posterior under the same hyperparameters.
With ``hyper_priors=True`` the lengthscales and outputscales of the action and noise kernels (and a
homoscedastic model's noise) get ``LogNormal(log θ_VI, hyper_prior_scale)`` priors, centred at the fitted values
(a data-dependent, empirical-Bayes choice; say so when you report it), and are sampled with the latents; this
needs plain ``RBFKernel`` / ``ScaleKernel(RBFKernel)`` kernels (the Gram is rebuilt in torch per step).
``mu0`` and ``beta`` stay fixed in both modes.

Chains run one after another (``num_chains`` separate single-chain Pyro ``MCMC`` runs, each seeded from
``SeedSequence(seed).spawn(num_chains)``; the global torch/numpy/random state is saved and restored; torch runs
single-threaded inside). By default each chain starts at the variational posterior mean (whitened) plus
``N(0, init_jitter²)`` in the whitened coordinates (``init="vi"``), so ``r_hat`` measures mixing within the
basin VI found, not whether other modes exist; ``init="uniform"`` is Pyro's ``init_to_uniform``.

Label switching: each chain's components are relabelled to the VI components by the Hungarian assignment on
the mean of ``f`` at the training inputs (``scipy.optimize.linear_sum_assignment`` on the squared distances;
``attrs["relabel"]`` lists each chain's permutation); ``pi``, ``f``, ``f_new``, ``z``, ``z_prob`` and
per-component hyperparameters follow the permutation, and ``v`` is then the stick representation of the
relabelled ``pi`` (:math:`v_m = \pi_m / (1 - \sum_{j<m}\pi_j)`).

Outputs beyond the sampled latents, per draw: ``f_new``, ``g_new`` at ``points`` from the exact GP
conditionals :math:`p(f_*\mid\mathbf f)` (marginal per point, as in the VI export), ``z_prob`` =
:math:`p(z_n\mid\boldsymbol\pi,\mathbf f,\mathbf g,\mathbf a_n)` (``sample_stats``) and ``z`` drawn from it,
``log_likelihood`` ``a [obs]`` (4.18 with :math:`z_n` summed out), ``posterior_predictive`` ``a``, and
``sample_stats`` ``diverging``. ``prior`` / ``prior_predictive`` are the VI export's (the same generative model
at the same hyperparameters).

Size: NUTS is refused (``ValueError``) above :data:`MAX_LATENT_DIM` unconstrained dimensions,
``N·D·(M + 1) + M − 1`` (heteroscedastic; ``N·D·M + M − 1`` homoscedastic; plus the hyperparameters), e.g.
``N = 100`` with ``M = 3``, ``D = 2``.

>>> import numpy as np
>>> from bdi_ppl.models import MHGP
>>> S = np.linspace(0, 3, 10)[:, None]
>>> m = MHGP(num_components=2, max_iter=3).fit(S, np.sin(S))
>>> idata = nuts_inference_data(m, num_samples=10, warmup_steps=10, num_chains=2, points=[[1.0]],
...                             max_tree_depth=4, disable_progbar=True)  # short trajectories: a quick look
>>> idata.posterior["f_new"].dims
('chain', 'draw', 'component', 'point', 'action_dim')
"""

from __future__ import annotations

import time

import arviz as az
import numpy as np
import pyro
import torch
from pyro.infer import MCMC, NUTS
from pyro.infer.autoguide.initialization import init_to_uniform, init_to_value
from scipy.optimize import linear_sum_assignment

import bdi_ppl
from bdi_ppl.inference.arviz_common import chain_rngs, check_draws, check_points, dataset
from bdi_ppl.mhgp.collapsed.terms import stick_weights
from bdi_ppl.mhgp.diagnostics.arviz import (
    _mixture_loglik,
    constant_data,
    group_sum,
    hyper_variables,
    loglik_attr,
    model_groups,
    schema,
)
from bdi_ppl.mhgp.diagnostics.nuts_problem import (
    _DT,
    INFERENCE_LIBRARY,
    MAX_LATENT_DIM,
    _check_size,
    _Problem,
    _sticks_of,
    component_loglik,
    mixture_loglik,
    nuts_latent_dim,
)
from bdi_ppl.mhgp.diagnostics.prior import DEFAULT_MAX_PRIOR_POINTS, sample_assignments, sample_prior
from bdi_ppl.mhgp.hyper import torch_threads

__all__ = ["MAX_LATENT_DIM", "nuts_inference_data", "nuts_latent_dim", "mixture_loglik", "INFERENCE_LIBRARY"]

def _init_values(problem: _Problem, post, rng: np.random.Generator, jitter: float) -> dict:
    """The whitened VI posterior means (``ε = 0`` when preconditioned) + ``N(0, jitter²)``, and the VI sticks'
    means: one chain's start."""
    M = problem.M
    vals: dict[str, torch.Tensor] = {}
    if problem.pre_f is None:
        u_f = np.stack([
            torch.linalg.solve_triangular(problem.Lf[m], torch.as_tensor(post.f_mean[m], dtype=_DT),
                                          upper=False).numpy().T for m in range(M)])  # [M, D, N]
    else:
        u_f = np.zeros((M, problem.D, problem.N))
    vals["eps_f"] = torch.as_tensor(u_f + jitter * rng.standard_normal(u_f.shape), dtype=_DT)
    if problem.het:
        if problem.pre_g is None:
            centred = torch.as_tensor(post.g_mean - problem.mu0.numpy()[None, :], dtype=_DT)
            u_g = torch.linalg.solve_triangular(problem.Lg, centred, upper=False).numpy().T
        else:
            u_g = np.zeros((problem.D, problem.N))
        vals["eps_g"] = torch.as_tensor(u_g + jitter * rng.standard_normal(u_g.shape), dtype=_DT)
    if M > 1:
        mean_v = post.beta_a[:-1] / (post.beta_a[:-1] + post.beta_b[:-1])
        vals["v"] = torch.as_tensor(np.clip(mean_v, 1e-3, 1 - 1e-3), dtype=_DT)
    if problem.hyper_priors:
        vals["f_lengthscale"] = torch.as_tensor(np.stack([ls for ls, _ in problem.f_spec]), dtype=_DT)
        if all(os is not None for _, os in problem.f_spec):
            vals["f_outputscale"] = torch.as_tensor([os for _, os in problem.f_spec], dtype=_DT)
        if problem.het:
            vals["g_lengthscale"] = torch.as_tensor(problem.g_spec[0], dtype=_DT)
            if problem.g_spec[1] is not None:
                vals["g_outputscale"] = torch.as_tensor(problem.g_spec[1], dtype=_DT)
        else:
            vals["noise"] = problem.noise.clone()
    return vals


def _run_chain(problem: _Problem, seed: int, init: dict | None, num_samples: int, warmup_steps: int,
               target_accept_prob: float, max_tree_depth: int, disable_progbar: bool) -> tuple[dict, np.ndarray]:
    """One seeded single-chain NUTS run; the global RNG state is restored afterwards."""
    state = pyro.util.get_rng_state()
    try:
        pyro.set_rng_seed(seed)
        strategy = init_to_value(values=init) if init is not None else init_to_uniform
        kernel = NUTS(problem.program, target_accept_prob=target_accept_prob, max_tree_depth=max_tree_depth,
                      init_strategy=strategy)
        mcmc = MCMC(kernel, num_samples=num_samples, warmup_steps=warmup_steps, num_chains=1,
                    disable_progbar=disable_progbar)
        mcmc.run()
        samples = {k: v.detach().numpy().copy() for k, v in mcmc.get_samples().items()}
        diverging = np.zeros(num_samples, dtype=bool)
        idx = np.asarray(mcmc.diagnostics().get("divergences", {}).get("chain 0", []), dtype=int)
        diverging[idx[(idx >= 0) & (idx < num_samples)]] = True
    finally:
        pyro.util.set_rng_state(state)
    return samples, diverging


def _derived(problem: _Problem, samples: dict, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Per-draw ``f``, ``g``, ``pi``, ``f_new``, ``g_new``, ``z_prob``, ``z``, log-likelihood, replicated ``a``."""
    M, N, D = problem.M, problem.N, problem.D
    K = samples["eps_f"].shape[0]
    u_f = np.stack([problem.u_of(samples["eps_f"][:, m], None if problem.pre_f is None else problem.pre_f[m])
                    for m in range(M)], 1)  # [K, M, D, N]
    u_g = problem.u_of(samples["eps_g"], problem.pre_g) if problem.het else None
    P = 0 if problem.X is None else problem.X.shape[0]
    A = problem.A.numpy()
    out = {"f": np.empty((K, M, N, D)), "g": np.empty((K, N, D)), "f_new": np.empty((K, M, P, D)),
           "g_new": np.empty((K, P, D))}
    same = not problem.hyper_priors
    fixed = problem.factors(None) if same else None
    for k in range(K):
        hyp = None
        if not same:
            hyp = {"f_ls": torch.as_tensor(samples["f_lengthscale"][k])}
            for key, name in (("f_os", "f_outputscale"), ("g_ls", "g_lengthscale"), ("g_os", "g_outputscale")):
                if name in samples:
                    hyp[key] = torch.as_tensor(samples[name][k])
        fs, gs = fixed if same else problem.factors(hyp)
        for m, (L, Ksn, kss) in enumerate(fs):
            u = torch.as_tensor(u_f[k, m].T)  # [N, D]
            out["f"][k, m] = (L @ u).numpy()
            if P:
                W = torch.linalg.solve_triangular(L, Ksn.T, upper=False)  # [N, P]: f_* | f mean = Wᵀ u
                var = (kss - (W ** 2).sum(0)).clamp_min(0.0)
                out["f_new"][k, m] = (W.T @ u).numpy() + np.sqrt(var.numpy())[:, None] * rng.standard_normal((P, D))
        if problem.het:
            L, Ksn, kss = gs
            u = torch.as_tensor(u_g[k].T)
            out["g"][k] = (problem.mu0[None, :] + L @ u).numpy()
            if P:
                W = torch.linalg.solve_triangular(L, Ksn.T, upper=False)
                var = (kss - (W ** 2).sum(0)).clamp_min(0.0)
                out["g_new"][k] = (problem.mu0[None, :] + W.T @ u).numpy() + np.sqrt(var.numpy())[:, None] \
                    * rng.standard_normal((P, D))
        else:
            noise = samples["noise"][k] if "noise" in samples else problem.noise.numpy()
            out["g"][k] = np.log(noise)[None, :]
            out["g_new"][k] = np.log(noise)[None, :]
    v = samples.get("v")
    pi = np.ones((K, 1)) if v is None else stick_weights(torch.as_tensor(v)).numpy()
    out["pi"] = pi
    comp = component_loglik(torch.as_tensor(A), torch.as_tensor(out["f"]).transpose(0, 1),
                            torch.as_tensor(out["g"])).numpy()  # [M, K, N]
    groups = None if problem.groups is None else problem.groups.numpy()
    if groups is not None:  # one z per group: p(z_e | π, f, g, a_e) from the group's summed log-likelihood
        comp = group_sum(comp, groups, int(groups.max()) + 1)  # [M, K, G]
    with np.errstate(divide="ignore"):
        logits = np.log(pi).T[:, :, None] + comp  # [M, K, N or G]
    logits -= logits.max(0, keepdims=True)
    prob = np.exp(logits)
    prob /= prob.sum(0, keepdims=True)
    out["z_prob"] = prob.transpose(1, 2, 0) if groups is None else prob.transpose(1, 2, 0)[:, groups]  # [K, N, M]
    return out


def _finish_draws(out: dict, A: np.ndarray, rng: np.random.Generator, groups: np.ndarray | None) -> None:
    """Sample ``z`` from ``z_prob``, the log-likelihood and replicated actions (after relabelling; with
    ``groups``, one assignment per group)."""
    K, M, N, D = out["f"].shape
    out["z"] = sample_assignments(rng, out["z_prob"], (K, N), groups)
    out["loglik"] = _mixture_loglik(A, out["pi"], out["f"], out["g"], groups)
    z_rep = sample_assignments(rng, out["pi"][:, None, :], (K, N), groups)
    f_z = np.take_along_axis(out["f"], z_rep[:, None, :, None].repeat(D, -1), 1)[:, 0]
    out["a_rep"] = f_z + np.exp(0.5 * out["g"]) * rng.standard_normal((K, N, D))


def _relabel(out: dict, samples: dict, vi_f_mean: np.ndarray) -> list[int]:
    """Permute the components of one chain to the VI components (Hungarian on the mean of ``f``)."""
    M = vi_f_mean.shape[0]
    chain_mean = out["f"].mean(0)  # [M, N, D]
    cost = ((vi_f_mean[:, None] - chain_mean[None]) ** 2).mean((-1, -2))  # [VI m, NUTS m']
    _, perm = linear_sum_assignment(cost)
    perm = [int(p) for p in perm]  # VI component i <- NUTS component perm[i]
    if perm != list(range(M)):
        for key in ("f", "f_new"):
            out[key] = out[key][:, perm]
        out["pi"] = out["pi"][:, perm]
        out["z_prob"] = out["z_prob"][..., perm]
        for name in ("f_lengthscale", "f_outputscale"):
            if name in samples:
                samples[name] = samples[name][:, perm]
    return perm


def nuts_inference_data(
    model,
    num_samples: int = 500,
    warmup_steps: int = 500,
    num_chains: int = 4,
    seed: int | None = 0,
    points: np.ndarray | None = None,
    *,
    hyper_priors: bool = False,
    hyper_prior_scale: float = 0.5,
    init: str = "vi",
    precondition: bool = True,
    init_jitter: float = 0.1,
    target_accept_prob: float = 0.8,
    max_tree_depth: int = 8,
    align: bool = True,
    disable_progbar: bool = False,
    max_prior_points: int = DEFAULT_MAX_PRIOR_POINTS,
) -> az.InferenceData:
    """Run NUTS on ``model``'s generative model (module docstring) and package the draws as the VI export does.

    :param model: a fitted :class:`~bdi_ppl.mhgp.MHGP` (small data: :data:`MAX_LATENT_DIM`).
    :param num_samples: kept draws per chain.
    :param warmup_steps: adaptation steps per chain (step size, diagonal mass matrix).
    :param num_chains: chains, run one after another.
    :param seed: seed of ``SeedSequence(seed).spawn(num_chains)`` (each chain: Pyro's seed, the start and the
        post-hoc draws of ``f_new``, ``g_new``, ``z``, replicated ``a``); ``None``: fresh entropy.
    :param points: ``[P, Q]`` states for ``f_new``, ``g_new``.
    :param hyper_priors: sample the kernel hyperparameters under ``LogNormal(log θ_VI, hyper_prior_scale)``.
    :param init: ``"vi"`` (start at the whitened VI mean + jitter) or ``"uniform"`` (Pyro's ``init_to_uniform``).
    :param precondition: sample ``ε`` with ``u = m_u + C_u ε``, ``(m_u, C_uC_uᵀ)`` the VI posterior of the
        whitened latents (the same target density; only NUTS's coordinates change).
    :param align: relabel each chain's components to the VI ones (Hungarian on the mean of ``f``).
    :param disable_progbar: hide Pyro's progress bar (one per chain).
    :raises ValueError: the model is too large for NUTS here, or a bad argument.
    """
    K, C = check_draws(num_samples, num_chains)
    if isinstance(warmup_steps, bool) or not isinstance(warmup_steps, (int, np.integer)) or warmup_steps < 0:
        raise ValueError(f"warmup_steps must be an integer >= 0; got {warmup_steps!r}")
    if init not in ("vi", "uniform"):
        raise ValueError(f"init must be 'vi' or 'uniform'; got {init!r}")
    model._check_fitted()
    dim = _check_size(model, hyper_priors)
    S, A = model.state_.S.numpy().copy(), model.state_.A.numpy().copy()
    N, D = A.shape
    Q, M = S.shape[1], model.num_components
    X = check_points(points, Q, "points")
    post = model.posterior()
    groups = model_groups(model)
    problem = _Problem(model, X, hyper_priors, hyper_prior_scale, precondition)
    run_rngs, init_rngs, draw_rngs = chain_rngs(seed, C, streams=3)
    seeds = [int(r.integers(2**31 - 1)) for r in run_rngs]
    chains, divs, perms = [], [], []
    t0 = time.perf_counter()
    with torch_threads(1), torch.no_grad():
        for c in range(C):
            start = _init_values(problem, post, init_rngs[c], init_jitter) if init == "vi" else None
            with torch.enable_grad():
                samples, diverging = _run_chain(problem, seeds[c], start, K, int(warmup_steps),
                                                target_accept_prob, max_tree_depth, disable_progbar)
            out = _derived(problem, samples, draw_rngs[c])
            perms.append(_relabel(out, samples, post.f_mean) if align and M > 1 else list(range(M)))
            _finish_draws(out, A, draw_rngs[c], groups)
            chains.append((out, samples))
            divs.append(diverging)
    wall = time.perf_counter() - t0

    draws: dict[str, np.ndarray] = {k: np.stack([o[k] for o, _ in chains]) for k in ("pi", "f", "g", "z")}
    if M > 1:
        draws["v"] = _sticks_of(draws["pi"])
    if X is not None:
        draws["f_new"] = np.stack([o["f_new"] for o, _ in chains])
        draws["g_new"] = np.stack([o["g_new"] for o, _ in chains])
    hyper_vals, hyper_dims, _ = hyper_variables(model, post.hyper)
    sampled = []
    for name, val in hyper_vals.items():
        if hyper_priors and name in chains[0][1]:
            arr = np.stack([s[name] for _, s in chains])
            draws[name] = arr.reshape((C, K) + val.shape)
            sampled.append(name)
        else:
            draws[name] = np.broadcast_to(val, (C, K) + val.shape)
    prior_rngs = chain_rngs(None if seed is None else seed + 1, C)
    prior_draws, prior_info = sample_prior(model, prior_rngs, K, int(max_prior_points))

    dims, coords = schema(M, N, D, Q, X, hyper_vals, hyper_dims, groups)
    fixed_hyper = [n for n in hyper_vals if n not in sampled]
    attrs = {
        "inference_library": INFERENCE_LIBRARY,
        "inference_library_version": bdi_ppl.__version__,
        "pyro_version": pyro.__version__,
        "model": f"MHGP(num_components={M}, heteroscedastic={model.heteroscedastic})",
        "num_components": M, "heteroscedastic": model.heteroscedastic,
        "num_obs": N, "state_dim": Q, "action_dim": D, "latent_dim": dim,
        "seed": seed, "chains": C, "draws_per_chain": K, "warmup_steps": int(warmup_steps),
        "init": init, "precondition": bool(precondition), "init_jitter": float(init_jitter),
        "target_accept_prob": float(target_accept_prob),
        "max_tree_depth": int(max_tree_depth), "wall_time_s": round(wall, 2),
        "parametrisation": "whitened GP latents f = L_K u, g = mu0 + L_Kg u_g; sticks on the logit scale; "
                           "z summed out (log-sum-exp)",
        "gram_jitter": problem.jitter,
        "hyper_priors": sampled,
        "hyper_prior": f"LogNormal(log VI value, {hyper_prior_scale})" if hyper_priors else "none (fixed)",
        "hyperparameters": list(hyper_vals),
        "point_valued": fixed_hyper + ([] if model.heteroscedastic or "noise" in sampled else ["g"])
        + (["pi"] if M == 1 else []),
        "relabel": [" ".join(map(str, p)) for p in perms],
        "relabel_rule": "chain components mapped to VI components by the Hungarian assignment on mean f",
        "f_new_g_new": "exact GP conditionals p(f*|f), p(g*|g) per draw, marginal per point",
        "log_likelihood": loglik_attr(groups),
        "prior": f"generative model at the fitted hyperparameters, at {prior_info['idx'].shape[0]} of {N} "
                 "training inputs",
    }
    z_prob = np.stack([o["z_prob"] for o, _ in chains])
    prior_coords = {**coords, "obs": prior_info["idx"]}
    groups = {
        "posterior": dataset(draws, dims, coords, attrs),
        "sample_stats": dataset({"z_prob": z_prob, "diverging": np.stack(divs)}, dims, coords, attrs),
        "log_likelihood": dataset({"a": np.stack([o["loglik"] for o, _ in chains])}, {"a": dims["loglik"]},
                                  coords, attrs),
        "posterior_predictive": dataset({"a": np.stack([o["a_rep"] for o, _ in chains])},
                                        {"a": ["obs", "action_dim"]}, coords, attrs),
        "observed_data": dataset({"a": A}, {"a": ["obs", "action_dim"]}, coords, attrs, chained=False),
        "constant_data": dataset(constant_data(S, X, groups), dims, coords, attrs, chained=False),
        "prior": dataset({k: v for k, v in prior_draws.items() if k != "a"}, dims, prior_coords, attrs),
        "prior_predictive": dataset({"a": prior_draws["a"]}, {"a": ["obs", "action_dim"]}, prior_coords, attrs),
    }
    return az.InferenceData(**groups)
