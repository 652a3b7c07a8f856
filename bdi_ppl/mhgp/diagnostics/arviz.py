r"""ArviZ export of a fitted :class:`~bdi_ppl.mhgp.MHGP`: :func:`to_inference_data`.

Draws come from the fitted variational posterior :math:`q(\mathbf v)q(\mathbf f)q(\mathbf g)q(\mathbf Z)`
(4.22)–(4.25), (B.2)–(B.14), in ``chains`` independent chains of ``num_samples`` independent draws each
(chain ``c`` uses ``numpy.random.default_rng(SeedSequence(seed).spawn(chains)[c])``; no global RNG), so
ArviZ's ``r_hat`` / ``ess`` are defined and should read ≈ 1 / ≈ ``chains · num_samples``. Draws of ``f``
and ``g`` are per point, from the *marginals* of :math:`q(\mathbf f)` and :math:`q(\mathbf g)` (the
correlations of ``q`` across points are not in the draws; every per-point summary, the pointwise
likelihood and the replicated actions need only the marginals). A later MCMC (NUTS) export can use the
same variable names, dims and coords.

Dims and coords: ``chain``, ``draw``, ``component`` (``0..M-1``), ``stick`` (``0..M-2``), ``obs``
(training points, ``0..N-1``), ``action_dim`` (``0..D-1``), ``state_dim`` (``0..Q-1``), ``point`` (the
user's ``points``, ``0..P-1``).

Groups and variables (``[...]`` after ``chain, draw``):

* ``posterior``

  - ``pi [component]``: stick weights :math:`\pi_m = v_m\prod_{j<m}(1-v_j)` (4.16), :math:`v_m\sim
    q(v_m) = \mathrm{Beta}(\gamma_{m,1}, \gamma_{m,2})` (B.1), :math:`v_M = 1`;
  - ``v [stick]``: the sticks :math:`v_1..v_{M-1}` (only if ``M > 1``);
  - ``f [component, obs, action_dim]``: latent actions :math:`f^{(m,d)}(\mathbf s_n)` from the marginals
    of :math:`q(\mathbf f)` (B.3)–(B.5) (omitted with ``store_f=False``);
  - ``g [obs, action_dim]``: log-noise :math:`g_d(\mathbf s_n)` from the marginals of :math:`q(\mathbf g)`
    (4.23)–(4.25); homoscedastic models: ``log noise_d`` in every draw;
  - ``z [obs]``: assignments :math:`z_n \sim q(z_n) = \mathrm{Cat}(\mathbf r_n)` (B.6);
  - ``f_new [component, point, action_dim]``, ``g_new [point, action_dim]`` (with ``points``): latent
    actions and log-noise at the user's states from the predictive marginals (4.31), (4.33) and (4.28),
    (4.29) (latent: no observation noise);
  - hyperparameters, each its point value repeated in every draw: ``f_<name> [component, ...]`` for the
    action kernels' hyperparameters (e.g. ``f_lengthscale``, ``f_outputscale``; ``f<m>_<name>`` for a
    hyperparameter only some components' kernels have), ``g_<name>`` for the noise kernel's
    (heteroscedastic), ``mu0 [action_dim]`` (heteroscedastic), ``noise [action_dim]`` (homoscedastic),
    ``beta``. Without a prior these are type-II maximum-likelihood estimates; with a ``PyroSample``
    prior they are the hyper-guide's values, and that guide is an ``AutoDelta`` (a point mass at the
    MAP), so they are again one value (``attrs["hyper_priors"]`` names them). A lengthscale of ``Q``
    entries (ARD) has a ``state_dim`` dim. Λ is a variational parameter of ``q(g)``, present through
    ``g``, not as a variable.

* ``sample_stats``: ``z_prob [obs, component]``, the probabilities each draw's ``z`` was sampled with.
  Here that is :math:`r_{nm}` in every draw (B.6): it parametrises the variational family, it is not a
  random quantity of the draw, so it is not in ``posterior`` (whose variables ``az.summary`` reports);
  its mean over draws is the posterior assignment probability, as it will be for an MCMC export that
  draws ``z`` per draw from :math:`p(z_n\mid\boldsymbol\pi,\mathbf f,\mathbf g,\mathbf a_n)`.
* ``log_likelihood``: ``a [obs]``, per draw
  :math:`\log\sum_m\pi_m\prod_d\mathcal N(a_{nd}\mid f^{(m,d)}_n, e^{g_{nd}})` (4.18 with :math:`z_n`
  summed out), so ``az.loo`` / ``az.waic`` work. Because every point has its own latent ``f_n`` and
  ``g_n``, PSIS-LOO's Pareto-k can be high: read ``loo.pareto_k``. A model fitted with one assignment per
  group (``fit(..., groups=)``, e.g. per demonstration) has ``a [group]`` instead,
  :math:`\log\sum_m\pi_m\prod_{n\in e}\prod_d\mathcal N(a_{nd}\mid f^{(m,d)}_n, e^{g_{nd}})` with
  :math:`z_e` summed out: the group is that model's exchangeable unit, so ``az.loo`` leaves one group out.
* ``posterior_predictive``: ``a [obs, action_dim]``, replicated actions from the distribution the
  likelihood evaluates: :math:`\tilde z_n\sim\mathrm{Cat}(\boldsymbol\pi)`,
  :math:`\tilde a_{nd}\sim\mathcal N(f^{(\tilde z_n,d)}_n, e^{g_{nd}})` (grouped: one :math:`\tilde z_e`
  per group, shared by its points; so are ``z`` and the prior's ``z``).
* ``observed_data``: ``a [obs, action_dim]``; ``constant_data``: ``S [obs, state_dim]``, with
  ``points``, ``points [point, state_dim]``, and for a grouped fit ``groups [obs]`` (labels ``0 … G − 1``).
* ``prior`` (``pi``, ``v``, ``f``, ``g``, ``z``) and ``prior_predictive`` (``a``): the generative model
  (4.14)–(4.18) at the training inputs **with the fitted hyperparameters**
  (:mod:`~bdi_ppl.mhgp.diagnostics.prior`); drawn at ``min(N, max_prior_points)`` evenly spaced
  training inputs (their indices are the ``obs`` coordinate of these two groups), since the GP draws
  need a dense Cholesky factor per kernel.
* ``attrs`` (every group): ``inference_library = "bdi_ppl variational EM"``, the model's settings, the
  ELBO, the seed, which posterior variables are point-valued (``point_valued``) and more.

Point-valued variables (the hyperparameters; ``g`` of a homoscedastic model; ``pi`` when ``M = 1``;
``z_n`` where ``r_n`` is one-hot) have no ``r_hat``: ``az.summary`` gives ``nan`` and NumPy's
``RuntimeWarning``. ``az.summary(idata, var_names=varying_var_names(idata))`` summarises the others.

Cost: about ``8 · C·K · N · D · (M + 4)`` bytes for ``C`` chains of ``K`` draws (``f`` alone is
``8·C·K·M·N·D``; ``store_f=False`` drops it; the point-valued variables and ``z_prob`` are broadcast views
of one copy). Measured with ``benchmarks/mhgp_arviz_export.py`` (``M = 5``, ``Q = D = 2``, 4 chains × 100
draws, a loaded 2-core machine): N = 1,000 in 1–2 s, 154 MB peak of numpy allocations; N = 10,000 in
5–7 s, 535 MB held by the record (``f``: 305 MB), 789 MB peak (484 MB with ``store_f=False``).

>>> import numpy as np, arviz as az
>>> from bdi_ppl.mhgp.model import MHGP
>>> S = np.linspace(0, 3, 20)[:, None]
>>> m = MHGP(num_components=2, max_iter=3).fit(S, np.sin(S))
>>> idata = m.to_inference_data(num_samples=50, chains=4, points=np.array([[0.5], [1.5]]))
>>> sorted(idata.groups())  # doctest: +NORMALIZE_WHITESPACE
['constant_data', 'log_likelihood', 'observed_data', 'posterior', 'posterior_predictive', 'prior',
 'prior_predictive', 'sample_stats']
>>> idata.posterior["f"].dims, idata.posterior["f_new"].shape
(('chain', 'draw', 'component', 'obs', 'action_dim'), (4, 50, 2, 2, 1))
>>> float(az.summary(idata, var_names=["pi"])["r_hat"].max()) < 1.05
True
"""

from __future__ import annotations

import arviz as az
import numpy as np
from scipy.special import logsumexp

import bdi_ppl
from bdi_ppl.inference.arviz_common import chain_rngs, check_draws, check_points, dataset, varying_var_names
from bdi_ppl.mhgp.diagnostics.prior import DEFAULT_MAX_PRIOR_POINTS, sample_assignments, sample_prior
from bdi_ppl.mhgp.hyper import sample_sites

__all__ = ["to_inference_data", "hyper_variables", "varying_var_names"]

INFERENCE_LIBRARY = "bdi_ppl variational EM"


# ---------------------------------------------------------------------------------------------- hyperparameters
def _short(rest: str) -> str:
    return rest.replace("base_kernel.", "").replace(".", "_")


def _flat_dims(name: str, value: np.ndarray, Q: int) -> tuple[np.ndarray, list[str]]:
    flat = np.asarray(value, dtype=np.float64).reshape(-1)
    if flat.size == 1:
        return flat.reshape(()), []
    return flat, ["state_dim" if name.endswith("lengthscale") and flat.size == Q else f"{name}_dim"]


def hyper_variables(model, hyper: dict) -> tuple[dict[str, np.ndarray], dict[str, list[str]], dict[str, str]]:
    """The hyperparameters of ``MHGPPosterior.hyper`` as ArviZ variables (values without chain/draw).

    :returns: ``(values, dims, names)``; ``names`` maps each key of ``hyper`` (e.g.
        ``"kernel_f.0.base_kernel.lengthscale"``) to its variable (``"f_lengthscale[0]"``; the index is
        the ``component`` coordinate of a stacked variable).
    """
    M, Q, D = model.num_components, model.state_.S.shape[1], model.state_.A.shape[1]
    values: dict[str, np.ndarray] = {}
    dims: dict[str, list[str]] = {}
    names: dict[str, str] = {}
    raw: list[dict[str, np.ndarray]] = [{} for _ in range(M)]  # per component: path below kernel_f.<m> -> value
    for key, val in hyper.items():
        if key.startswith("kernel_f."):
            _, m, rest = key.split(".", 2)
            raw[int(m)][rest] = np.asarray(val)
    per_comp: list[dict[str, tuple[str, np.ndarray]]] = []  # short name -> (path, value)
    for comp in raw:
        shorts = [_short(r) for r in comp]
        unique = len(set(shorts)) == len(shorts)  # else "base_kernel." is needed to tell two apart
        per_comp.append({(_short(r) if unique else r.replace(".", "_")): (r, v) for r, v in comp.items()})
    for short in sorted({k for c in per_comp for k in c}):
        name = "f_" + short
        if all(short in c and c[short][1].size == per_comp[0][short][1].size for c in per_comp):
            flats = [_flat_dims(name, c[short][1], Q) for c in per_comp]
            values[name] = np.stack([fl for fl, _ in flats])
            dims[name] = ["component"] + flats[0][1]
            names.update({f"kernel_f.{m}.{c[short][0]}": f"{name}[{m}]" for m, c in enumerate(per_comp)})
        else:  # a hyperparameter only some components' kernels have
            for m, c in enumerate(per_comp):
                if short in c:
                    nm = f"f{m}_{short}"
                    values[nm], dims[nm] = _flat_dims(nm, c[short][1], Q)
                    names[f"kernel_f.{m}.{c[short][0]}"] = nm
    for key, val in hyper.items():
        if key.startswith("kernel_g."):
            nm = "g_" + _short(key[len("kernel_g."):])
            values[nm], dims[nm] = _flat_dims(nm, val, Q)
            names[key] = nm
        elif key in ("mu0", "noise"):
            values[key], dims[key] = np.asarray(val, dtype=np.float64).reshape(D), ["action_dim"]
            names[key] = key
        elif key == "beta":
            values[key], dims[key] = np.asarray(val, dtype=np.float64).reshape(()), []
            names[key] = key
    return values, dims, names


def _prior_keys(model) -> list[str]:
    """Keys (as in ``MHGPPosterior.hyper``) of the hyperparameters that carry a ``PyroSample`` prior."""
    paths = {id(mod): path for path, mod in model.named_modules()}
    out = []
    for mod, raw in sample_sites(model):
        name = raw[4:] if raw.startswith("raw_") else raw
        out.append(".".join(p for p in (paths[id(mod)], name) if p))
    return out


# ---------------------------------------------------------------------------------------------- draws
def _sticks_q(rng: np.random.Generator, K: int, beta_a: np.ndarray, beta_b: np.ndarray, M: int):
    if M == 1:
        return None, np.ones((K, 1))
    v = rng.beta(beta_a[:-1], beta_b[:-1], size=(K, M - 1))
    ones = np.ones((K, 1))
    return v, np.concatenate([v, ones], 1) * np.concatenate([ones, np.cumprod(1 - v, 1)], 1)


def group_sum(x: np.ndarray, groups: np.ndarray, num_groups: int) -> np.ndarray:
    """``[..., G]`` sums of ``x [..., N]`` over the points of each group (``groups [N]`` labels ``0 … G − 1``)."""
    return np.stack([x[..., groups == e].sum(-1) for e in range(num_groups)], -1)


def model_groups(model) -> np.ndarray | None:
    """``[N]`` the assignment group of each training point (``MHGP.fit(..., groups=)``, labels ``0 … G − 1``),
    or ``None`` (one assignment per point)."""
    return None if model.state_.groups is None else model.state_.groups.numpy().copy()


def loglik_attr(groups: np.ndarray | None) -> str:
    """The ``log_likelihood`` attribute: what the pointwise (or groupwise) log-likelihood is."""
    if groups is None:
        return "log sum_m pi_m prod_d N(a_nd | f_mnd, exp(g_nd)) per draw and point (z_n summed out)"
    return "log sum_m pi_m prod_{n in e} prod_d N(a_nd | f_mnd, exp(g_nd)) per draw and group e (z_e summed out)"


def constant_data(S: np.ndarray, X: np.ndarray | None, groups: np.ndarray | None) -> dict[str, np.ndarray]:
    """``constant_data``'s variables: the training states, the user's ``points`` and the assignment groups."""
    return {"S": S.copy(), **({} if X is None else {"points": X}), **({} if groups is None else {"groups": groups})}


def _mixture_loglik(A: np.ndarray, pi: np.ndarray, f: np.ndarray, g: np.ndarray,
                    groups: np.ndarray | None = None) -> np.ndarray:
    """``[K, N]`` :math:`\\log\\sum_m\\pi_m\\prod_d\\mathcal N(a_{nd}\\mid f_{mnd}, e^{g_{nd}})` (log-sum-exp; 4.18
    with :math:`z_n` summed out), or, with ``groups [N]`` (one assignment per group, ``fit(..., groups=)``),
    ``[K, G]`` :math:`\\log\\sum_m\\pi_m\\prod_{n\\in e}\\prod_d\\mathcal N(a_{nd}\\mid f_{mnd}, e^{g_{nd}})`
    (:math:`z_e` summed out)."""
    prec, log_norm = np.exp(-g), (np.log(2 * np.pi) + g).sum(-1)  # [K, N, D], [K, N]
    comp = np.stack([-0.5 * (log_norm + ((A[None] - f[:, m]) ** 2 * prec).sum(-1)) for m in range(f.shape[1])], 1)
    if groups is not None:
        comp = group_sum(comp, groups, int(groups.max()) + 1)  # [K, M, G]
    with np.errstate(divide="ignore"):
        return logsumexp(np.log(pi)[:, :, None] + comp, axis=1)  # over m of [K, M, N]: no [K, M, N, D] temporaries


def _check_settings(points, max_prior_points, Q: int) -> np.ndarray | None:
    X = check_points(points, Q, "points")
    if isinstance(max_prior_points, bool) or not isinstance(max_prior_points, (int, np.integer)) \
            or max_prior_points < 1:
        raise ValueError(f"max_prior_points must be an integer >= 1; got {max_prior_points!r}")
    return X


def schema(M: int, N: int, D: int, Q: int, X: np.ndarray | None, hyper_vals: dict, hyper_dims: dict,
           groups: np.ndarray | None = None) -> tuple[dict[str, list[str]], dict[str, np.ndarray]]:
    """The dims and coords of an MHGP InferenceData (this export's and the NUTS reference's,
    :mod:`~bdi_ppl.mhgp.diagnostics.nuts`, so the two line up variable by variable). With ``groups [N]`` (one
    assignment per group) there is a ``group`` coordinate ``0 … G − 1``: ``log_likelihood`` is per group
    (``dims["loglik"]``) and ``constant_data`` holds ``groups [obs]``."""
    dims = {
        "loglik": ["obs" if groups is None else "group"], "groups": ["obs"],
        "pi": ["component"], "v": ["stick"], "f": ["component", "obs", "action_dim"],
        "g": ["obs", "action_dim"], "z": ["obs"], "f_new": ["component", "point", "action_dim"],
        "g_new": ["point", "action_dim"], "z_prob": ["obs", "component"], "S": ["obs", "state_dim"],
        "points": ["point", "state_dim"], **hyper_dims,
    }
    coords = {
        "component": np.arange(M), "stick": np.arange(max(M - 1, 0)), "obs": np.arange(N),
        "action_dim": np.arange(D), "state_dim": np.arange(Q),
        "point": np.arange(0 if X is None else X.shape[0]),
        **({} if groups is None else {"group": np.arange(int(groups.max()) + 1)}),
    }
    for name, d in hyper_dims.items():
        for dim in d:
            if dim not in coords:
                coords[dim] = np.arange(hyper_vals[name].shape[d.index(dim)])
    return dims, coords


def to_inference_data(
    model,
    num_samples: int = 100,
    chains: int = 4,
    seed: int | None = 0,
    points: np.ndarray | None = None,
    *,
    store_f: bool = True,
    max_prior_points: int = DEFAULT_MAX_PRIOR_POINTS,
) -> az.InferenceData:
    """Draw from the fitted variational posterior (and the prior) and package the draws for ArviZ (groups,
    variables and dims: the module docstring).

    :param model: a fitted :class:`~bdi_ppl.mhgp.MHGP`.
    :param num_samples: draws per chain (``≥ 1``).
    :param chains: independent chains (``≥ 1``; ``r_hat`` needs ``≥ 2``).
    :param seed: seed of ``SeedSequence(seed).spawn(chains)``; ``None``: fresh entropy (not reproducible).
    :param points: ``[P, Q]`` states at which to draw ``f_new`` and ``g_new``.
    :param store_f: keep ``f`` (``[M, N, D]`` per draw, the largest array) in ``posterior``; the likelihood
        and the replicated actions use the same draws either way.
    :param max_prior_points: the prior's GP draws are at at most this many training inputs.
    """
    K, C = check_draws(num_samples, chains)
    model._check_fitted()
    S, A = model.state_.S.numpy(), model.state_.A.numpy()
    N, D = A.shape
    Q, M = S.shape[1], model.num_components
    X = _check_settings(points, max_prior_points, Q)
    post = model.posterior()
    if X is not None:
        predictor = model.predictor()
        fn_mean, fn_var = predictor.components(X)  # [M, P, D] latent (4.31, 4.33)
        gn_mean, gn_var = predictor.disturbance(X)  # [P, D] (4.28, 4.29)
    post_rngs, prior_rngs = chain_rngs(seed, C, streams=2)

    draws: dict[str, np.ndarray] = {
        "pi": np.empty((C, K, M)), "g": np.empty((C, K, N, D)), "z": np.empty((C, K, N), dtype=np.int64),
    }
    if M > 1:
        draws["v"] = np.empty((C, K, M - 1))
    if store_f:
        draws["f"] = np.empty((C, K, M, N, D))
    if X is not None:
        draws["f_new"] = np.empty((C, K, M, X.shape[0], D))
        draws["g_new"] = np.empty((C, K, X.shape[0], D))
    groups = model_groups(model)  # one assignment per group: each group's z_e, shared by its points
    loglik = np.empty((C, K, N if groups is None else int(groups.max()) + 1))
    a_rep = np.empty((C, K, N, D))
    f_sd, g_sd = np.sqrt(post.f_var), np.sqrt(post.g_var)
    for c, rng in enumerate(post_rngs):
        v, pi = _sticks_q(rng, K, post.beta_a, post.beta_b, M)
        f = rng.standard_normal((K, M, N, D))  # in place: f = f_mean + f_sd · ε, one [K, M, N, D] buffer
        f *= f_sd
        f += post.f_mean
        g = rng.standard_normal((K, N, D))
        g *= g_sd
        g += post.g_mean
        draws["z"][c] = sample_assignments(rng, post.resp[None], (K, N), groups)
        loglik[c] = _mixture_loglik(A, pi, f, g, groups)
        z_rep = sample_assignments(rng, pi[:, None, :], (K, N), groups)
        f_z = np.take_along_axis(f, z_rep[:, None, :, None].repeat(D, -1), 1)[:, 0]
        a_rep[c] = f_z + np.exp(0.5 * g) * rng.standard_normal((K, N, D))
        draws["pi"][c], draws["g"][c] = pi, g
        if v is not None:
            draws["v"][c] = v
        if store_f:
            draws["f"][c] = f
        if X is not None:  # last, so passing points never changes the other draws
            draws["f_new"][c] = fn_mean[None] + np.sqrt(fn_var)[None] * rng.standard_normal((K,) + fn_mean.shape)
            draws["g_new"][c] = gn_mean[None] + np.sqrt(gn_var)[None] * rng.standard_normal((K,) + gn_mean.shape)

    hyper_vals, hyper_dims, hyper_names = hyper_variables(model, post.hyper)
    for name, val in hyper_vals.items():  # one value, repeated (a read-only view, no copies)
        draws[name] = np.broadcast_to(val, (C, K) + val.shape)
    prior_draws, prior_info = sample_prior(model, prior_rngs, K, int(max_prior_points))

    dims, coords = schema(M, N, D, Q, X, hyper_vals, hyper_dims, groups)
    homo_g = [] if model.heteroscedastic else ["g"]
    prior_keys = _prior_keys(model)
    ranks = model.ranks
    attrs = {
        "inference_library": INFERENCE_LIBRARY,
        "inference_library_version": bdi_ppl.__version__,
        "model": f"MHGP(num_components={M}, heteroscedastic={model.heteroscedastic})",
        "num_components": M, "heteroscedastic": model.heteroscedastic,
        "num_obs": N, "state_dim": Q, "action_dim": D,
        "kernel_f": [type(k).__name__ for k in model.kernel_f], "kernel_g": type(model.kernel_g).__name__,
        "ranks_f": ["dense" if r is None else r for r in ranks["f"]],
        "rank_g": "dense" if ranks["g"] is None else ranks["g"],
        "elbo": float(post.elbo), "em_loops": int(model.n_iter),
        "seed": seed, "chains": C, "draws_per_chain": K,
        "draws": "independent draws from the variational posterior; chains are SeedSequence(seed).spawn(chains)",
        "f_g_draws": "per point from the marginals of q(f), q(g) (no correlation across points)",
        "hyperparameters": list(hyper_vals),
        "hyperparameter_values": "point estimates repeated in every draw: type-II ML, or the AutoDelta "
                                 "hyper-guide's MAP where a PyroSample prior is placed",
        "hyper_priors": [hyper_names.get(k, k) for k in prior_keys],
        "point_valued": list(hyper_vals) + homo_g + (["pi"] if M == 1 else []),
        "log_likelihood": loglik_attr(groups),
        "prior": f"generative model at the fitted hyperparameters, at {prior_info['idx'].shape[0]} of {N} "
                 f"training inputs (obs coordinate = their indices; max_prior_points={int(max_prior_points)})",
        "prior_jitter": prior_info["jitter"],
    }
    prior_coords = {**coords, "obs": prior_info["idx"]}
    post_vars = {k: draws[k] for k in draws}
    groups = {
        "posterior": dataset(post_vars, dims, coords, attrs),
        "sample_stats": dataset({"z_prob": np.broadcast_to(post.resp, (C, K, N, M))}, dims, coords, attrs),
        "log_likelihood": dataset({"a": loglik}, {"a": dims["loglik"]}, coords, attrs),
        "posterior_predictive": dataset({"a": a_rep}, {"a": ["obs", "action_dim"]}, coords, attrs),
        "observed_data": dataset({"a": A.copy()}, {"a": ["obs", "action_dim"]}, coords, attrs, chained=False),
        "constant_data": dataset(constant_data(S, X, groups), dims, coords, attrs, chained=False),
        "prior": dataset({k: v for k, v in prior_draws.items() if k != "a"}, dims, prior_coords, attrs),
        "prior_predictive": dataset({"a": prior_draws["a"]}, {"a": ["obs", "action_dim"]}, prior_coords, attrs),
    }
    return az.InferenceData(**groups)
