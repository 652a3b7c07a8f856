r"""Cached predictive factors of a fitted :class:`~bdi_ppl.mhgp.MHGP` and its prediction record.

Prediction (4.27)–(4.34) at a new state :math:`\mathbf s_*`, per component ``m`` and dimension ``d``:

.. math::

    \mu_*^{(m)} = \mathbf k_{f*}^{(m)\top}(\mathbf K_f^{(m)} + \mathbf B^{-1})^{-1}\mathbf a
                = \mathbf k_{f*}^{(m)\top}\boldsymbol\alpha^{(m)},                       \quad (4.31)

    c_*^{2(m)} = k_{f**}^{(m)} - \|\mathbf L^{-1}\mathbf B^{1/2}\mathbf k_{f*}^{(m)}\|^2,       \quad (4.33)

    \mu_{g*} = \mathbf k_{g*}^\top(\boldsymbol\lambda - \tfrac12) + \mu_0,\qquad
    \sigma^2_{g*} = k_{g**} - \|\mathbf L_g^{-1}\boldsymbol\Lambda^{1/2}\mathbf k_{g*}\|^2,   \quad (4.28, 4.29)

    \sigma_*^{2(m)} = c_*^{2(m)} + \exp(\mu_{g*} + \sigma^2_{g*}/2),\qquad
    \hat m = \arg\max_m 1/\textstyle\sum_d\sigma_*^{2(m,d)}.                                \quad (4.32, 4.34)

(The thesis writes :math:`\mathbf R^{-1}` in (4.31)/(4.33) for the :math:`\mathbf B^{-1}` of (B.4).)
For ``D > 1`` the selection uses the summed variance over dimensions. Components holding less than
one point's worth of responsibility (``Σ_n r_nm < 1``) are never selected. The next iteration's
disturbance is :math:`\sigma^2_{k+1}(\mathbf s_*) = e^{\mu_{g*}}` (homoscedastic: the learned noise).

Everything is cached after ``fit`` as, per component, basis inputs, coefficients and variance forms
``Q_d`` (mean ``k_*·coef``, latent variance ``k** − k_*ᵀQ_d k_*``): on the dense path the basis is the
component's active points (``coef = α``, ``Q = B½(I + B½KB½)⁻¹B½``), on the low-rank path the
Nyström pivots (``collapsed.lowrank``), and likewise for ``q(g)``. A prediction costs ``O(M·n_b²·D)``;
nothing ``O(N³)``.
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass

import gpytorch
import numpy as np
import torch
from scipy.spatial import cKDTree

from bdi_ppl.mhgp.collapsed.bound import collapsed_bound
from bdi_ppl.mhgp.collapsed.grams import grams_f, qg
from bdi_ppl.mhgp.hyper import hyper_values

try:  # single-threaded BLAS for the small products of one prediction (threads only contend here)
    from threadpoolctl import ThreadpoolController

    _CONTROLLER = ThreadpoolController()

    def blas1():
        return _CONTROLLER.limit(limits=1, user_api="blas")

except ImportError:  # pragma: no cover
    blas1 = nullcontext

__all__ = ["MHGPPrediction", "MHGPPredictor", "predictive_loglik", "blas1"]


@dataclass(frozen=True)
class MHGPPrediction:
    """Prediction record: ``mean, var [M,N*,D]`` per component (4.31, 4.32); ``selected [N*]``
    (4.34); ``action [N*,D]`` the selected component's mean; ``disturbance [N*,D]`` = exp(μ_g*);
    ``g_mean, g_var [N*,D]`` of q(g*) (4.28, 4.29); ``weights [M]`` = E_q[π_m]."""

    mean: np.ndarray
    var: np.ndarray
    selected: np.ndarray
    action: np.ndarray
    disturbance: np.ndarray
    g_mean: np.ndarray
    g_var: np.ndarray
    weights: np.ndarray


def _rbf_params(kernel) -> tuple[np.ndarray, float] | None:
    """``(lengthscale [Q or 1], outputscale)`` if ``kernel`` is a plain (Scale)RBF, else ``None``."""
    scale = 1.0
    k = kernel
    if isinstance(k, gpytorch.kernels.ScaleKernel):
        if k.active_dims is not None:
            return None
        scale = float(k.outputscale)
        k = k.base_kernel
    if not isinstance(k, gpytorch.kernels.RBFKernel) or k.active_dims is not None:
        return None
    return k.lengthscale.detach().numpy().reshape(-1).copy(), scale


def predictive_loglik(mean: np.ndarray, var: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``[M, N]``: ``Σ_d log N(a_nd; μ*_md, σ²*_md)`` of actions ``A [N, D]`` under each component's predictive
    ``mean, var [M, N, D]`` ((4.31), (4.32)): what ``episode_gate`` and the predictive continued start weigh."""
    return -0.5 * (np.log(2 * np.pi * var) + (A[None] - mean) ** 2 / var).sum(-1)


class MHGPPredictor:
    """Cached predictive factors of a fitted :class:`MHGP` (numpy)."""

    @classmethod
    def build(cls, model) -> MHGPPredictor:
        """The collapsed engine's predictor: per component the active points (or Nyström pivots) as basis."""
        st = model.state_
        q_g = qg(model)
        bv = collapsed_bound(grams_f(model), st.A, st.r, st.beta_a, st.beta_b, q_g, model.beta,
                             z_weights=st.z_weights)
        S = st.S.numpy()
        parts_f = []
        for fac in bv.factors:
            basis, coef, Q = fac.predictive()
            parts_f.append((S[basis.numpy()], coef.numpy(), Q.numpy()))
        part_g = None
        if model.heteroscedastic:
            basis, coef, Q = q_g.predictive()
            part_g = (S[basis.numpy()], coef.numpy(), Q.numpy())
        return cls.from_parts(model, parts_f, part_g)

    @classmethod
    def from_parts(cls, model, parts_f: list[tuple], part_g: tuple | None) -> MHGPPredictor:
        """A predictor from per-component ``(basis inputs [n_b, Q], coef [D, n_b], Q [D, n_b, n_b])`` (a new state's
        mean ``k_*·coef``, latent variance ``k** − k_*ᵀ Q k_*``), the noise GP's (``None`` when homoscedastic), and
        the model's fitted q(Z), q(v) and settings; any engine's factors take this form."""
        self = cls()
        self.model = model
        st = model.state_
        A, r = st.A, st.r
        self.S = st.S.numpy().copy()
        self._tree = None  # a k-d tree of S, built at the first gated or local selection
        self.D = A.shape[1]
        self.M = model.num_components
        # per component: basis inputs (active points, Nyström pivots or inducing inputs), coefficients, variance forms
        self.basis = [b for b, _, _ in parts_f]
        self.coef = [c for _, c, _ in parts_f]
        self.Q = [Q for _, _, Q in parts_f]
        # Σ_d Q_d: the summed latent variance Σ_d c²_d (all act() needs to select) in one product
        self.Qsum = [Q.sum(0) for Q in self.Q]
        self.rbf = [_rbf_params(k) for k in model.kernel_f]
        self.basis_scaled = [
            None if p is None else b / p[0] for p, b in zip(self.rbf, self.basis, strict=True)
        ]
        Nm = r.sum(0).numpy()
        min_mass = model.min_component_mass
        self.active = Nm >= min_mass if np.any(Nm >= min_mass) else np.ones(self.M, bool)
        self.select, self.select_k, self.select_min_resp = model.select, model.select_k, model.select_min_resp
        self.episode_gate = model.episode_gate
        self.resp = r.numpy().copy()
        a, b = st.beta_a.numpy(), st.beta_b.numpy()
        ev = np.append(a / (a + b), 1.0)
        self.weights = ev * np.concatenate([[1.0], np.cumprod(1 - ev[:-1])])
        self.het = model.heteroscedastic
        if self.het:
            self.basis_g, self.coef_g, self.Q_g = part_g
            self.mu0 = model.mu0.detach().numpy()
            self.rbf_g = _rbf_params(model.kernel_g)
        else:
            self.noise = model.noise.detach().numpy().copy()
        return self

    # -------------------------------------------------------------- kernels
    def _kf(self, m: int, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``k(X, basis) [N*, n_b]`` and ``k(X, X)`` diagonal ``[N*]`` of component ``m``."""
        p = self.rbf[m]
        if p is not None:
            Xs = X / p[0]
            d2 = ((Xs[:, None, :] - self.basis_scaled[m][None, :, :]) ** 2).sum(-1)
            return p[1] * np.exp(-0.5 * d2), np.full(X.shape[0], p[1])
        return self._torch_kernel(self.model.kernel_f[m], X, self.basis[m])

    def _torch_kernel(self, kernel, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with torch.no_grad(), hyper_values(self.model):
            Xt, Yt = torch.as_tensor(X, dtype=torch.float64), torch.as_tensor(Y, dtype=torch.float64)
            return kernel(Xt, Yt).to_dense().numpy(), kernel(Xt, diag=True).numpy()

    def _kg(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.rbf_g
        if p is not None:
            d2 = (((X[:, None, :] - self.basis_g[None, :, :]) / p[0]) ** 2).sum(-1)
            return p[1] * np.exp(-0.5 * d2), np.full(X.shape[0], p[1])
        return self._torch_kernel(self.model.kernel_g, X, self.basis_g)

    # -------------------------------------------------------------- prediction
    def _check(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.S.shape[1]:
            raise ValueError(f"S_new must be [N*, {self.S.shape[1]}]; got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("S_new contains NaN or inf")
        return X

    def components(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-component mean and latent variance ``c²`` ``[M, N*, D]``."""
        n = X.shape[0]
        mean = np.zeros((self.M, n, self.D))
        c2 = np.zeros((self.M, n, self.D))
        for m in range(self.M):
            k, kss = self._kf(m, X)
            mean[m] = k @ self.coef[m].T
            if k.shape[1]:
                quad = np.einsum("sn,dnk,sk->sd", k, self.Q[m], k)  # k*ᵀ Q_d k*
                c2[m] = np.maximum(kss[:, None] - quad, 0.0)
            else:
                c2[m] = kss[:, None]
        return mean, c2

    def disturbance(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``q(g*)`` mean and variance ``[N*, D]`` (4.28, 4.29)."""
        if not self.het:
            return np.log(self.noise)[None, :].repeat(X.shape[0], 0), np.zeros((X.shape[0], self.D))
        k, kss = self._kg(X)
        mu = k @ self.coef_g.T + self.mu0
        quad = np.einsum("sn,dnk,sk->sd", k, self.Q_g, k)
        return mu, np.maximum(kss[:, None] - quad, 0.0)

    def predict(self, S_new: np.ndarray) -> MHGPPrediction:
        with blas1():
            return self._predict(S_new)

    def _predict(self, S_new: np.ndarray) -> MHGPPrediction:
        X = self._check(S_new)
        mean, c2 = self.components(X)
        g_mean, g_var = self.disturbance(X)
        var = c2 + np.exp(g_mean + 0.5 * g_var)[None]
        if self.select == "local":
            sel = np.array([self._local_choice(x) for x in X], dtype=int)
        else:
            allowed = np.stack([self._allowed(x) for x in X], axis=1)  # [M, N*]
            total = np.where(allowed, var.sum(-1), np.inf)
            sel = np.argmin(total, axis=0)
        action = mean[sel, np.arange(X.shape[0])]
        return MHGPPrediction(
            mean=mean, var=var, selected=sel, action=action, disturbance=np.exp(g_mean),
            g_mean=g_mean, g_var=g_var, weights=self.weights.copy(),
        )

    def act(self, state: np.ndarray) -> np.ndarray:
        """Selected component's mean at one state (4.34); the disturbance term is common to all
        components, so selection needs only the ``c²``."""
        with blas1():
            return self._act(state)

    def _local_resp(self, x: np.ndarray) -> np.ndarray:
        """``[M]``: each component's mean responsibility ``r_nm`` over the ``select_k`` training points
        nearest to ``x`` (Euclidean, in state space)."""
        k = min(self.select_k, self.S.shape[0])
        if k == self.S.shape[0]:
            return self.resp.mean(0)
        if self._tree is None:  # O(log N) a query instead of a pass over every training state
            self._tree = cKDTree(self.S)
        _, near = self._tree.query(x, k=k)
        return self.resp[np.atleast_1d(near)].mean(0)

    def _local_choice(self, x: np.ndarray) -> int:
        """``select="local"``: the active component with the largest local responsibility at ``x``."""
        return int(np.argmax(np.where(self.active, self._local_resp(x), -np.inf)))

    def _allowed(self, x: np.ndarray) -> np.ndarray:
        """``[M]`` bool: the components (4.34) may choose from at ``x``. ``"variance"``: every active one;
        ``"gated"``: the active ones holding at least ``select_min_resp`` of the local responsibility
        (all active ones if none does), so a component cannot be chosen where it explains no data."""
        if self.select != "gated":
            return self.active
        ok = self.active & (self._local_resp(x) >= self.select_min_resp)
        return ok if ok.any() else self.active

    def episode_act(self, state: np.ndarray, loglik: np.ndarray) -> np.ndarray:
        """One action of an episode under ``episode_gate`` (see :class:`~bdi_ppl.mhgp.MHGP`): ``loglik [M]``
        holds ``log Π_τ N(a_τ; μ*_m(s_τ), σ²*_m(s_τ))`` over the episode's earlier steps (zeros at its start)
        and is updated in place with this step's action."""
        with blas1():
            x = self._check(state)
            mean, c2 = self.components(x)
            g_mean, g_var = self.disturbance(x)
            var = c2 + np.exp(g_mean + 0.5 * g_var)[None]  # [M, 1, D] (4.31), (4.32)
            logl = np.where(self.active, loglik, -np.inf)
            share = np.exp(logl - logl.max())
            share /= share.sum()
            plausible = self.active & ((share >= self.select_min_resp) | (share == share.max()))
            if self.select == "local":
                m = int(np.argmax(np.where(plausible, self._local_resp(x[0]), -np.inf)))
            else:
                both = plausible & self._allowed(x[0]) if self.select == "gated" else plausible
                allowed = both if both.any() else plausible
                m = int(np.argmin(np.where(allowed, var[:, 0].sum(-1), np.inf)))  # (4.34)
            action = mean[m, 0]
            loglik += np.where(self.active, predictive_loglik(mean, var, action[None])[:, 0], -np.inf)
            return action.copy()

    def _act(self, state: np.ndarray) -> np.ndarray:
        x = np.asarray(state, dtype=np.float64).reshape(1, -1)
        if self.select == "local":
            m = self._local_choice(x[0])
            k, _ = self._kf(m, x)
            return self.coef[m] @ k[0]
        best, best_v, best_mean = -1, np.inf, None
        allowed = self._allowed(x[0])
        for m in range(self.M):
            if not allowed[m]:
                continue
            p = self.rbf[m]
            if p is not None:
                d = self.basis_scaled[m] - x[0] / p[0]
                k = p[1] * np.exp(-0.5 * np.einsum("nq,nq->n", d, d))
                kss = p[1]
            else:
                k2, kss2 = self._kf(m, x)
                k, kss = k2[0], kss2[0]
            v = kss * self.D - k @ (self.Qsum[m] @ k) if k.size else kss * self.D
            if v < best_v:
                best, best_v, best_mean = m, v, self.coef[m] @ k
        return best_mean if best >= 0 else np.zeros(self.D)
