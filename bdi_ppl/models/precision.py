"""Demonstrator-perceived precision from demonstrator speed (thesis section 3.4.1).

A heteroscedastic speed model

.. math::  V_\\lambda(v \\mid s) = \\mathcal{N}(v \\mid \\mu_\\lambda(s), \\sigma^2_\\lambda(s))   \\qquad (3.1)

with two networks (one batched :class:`~bdi_ppl.models.nets.BatchedMLP` of two heads): a sigmoid mean
head over speeds scaled to ``[0, 1]`` (``v / v_max`` of the training speeds) and an identity
log-variance head (Table A.1). It is trained by the negative log-likelihood

.. math::  L(V_\\lambda \\mid D) = \\sum_t -\\log \\mathcal{N}(v^*_t \\mid \\mu_\\lambda(s_t), \\sigma^2_\\lambda(s_t)),
           \\qquad \\lambda' = \\arg\\min_\\lambda L   \\qquad (3.2, 3.3)

written as a Pyro model (``pyro.sample("v", Normal(mu, sigma), obs=v)`` in a data plate) fitted by SVI
with a point-estimate guide (empty guide = maximum likelihood; :class:`AutoDelta` = MAP once a user
puts ``PyroSample`` priors on weights). As in (3.2) the loss of a step is the *sum* over its minibatch
(Adam's weight decay 2.5e-3 of Table A.1 is applied to that sum). The precision estimators are

.. math::  \\mathrm{Pre}^\\mu(s) = \\mu_\\lambda(s)^{-1}, \\qquad
           \\mathrm{Pre}^{UCB}(s) = (\\mu_\\lambda(s) + \\sigma_\\lambda(s))^{-1}

in original speed units (units⁻¹). States are standardised inside the model (``x_scaler``); speeds
are divided by their training maximum (``v_scale``). A fit starts the output biases at the data
(``sigmoid(b_μ) = mean v``, ``b_logσ² = log var v``) and first fits μ alone for ``warmup_epochs``.
Fit time: ~3-4 s for 1000 points on one busy CPU core (``fit_report`` has epochs / seconds).

>>> import numpy as np
>>> s = np.linspace(-1, 1, 200)[:, None]
>>> v = np.where(np.abs(s[:, 0]) < 0.3, 0.1, 1.0)
>>> pe = PrecisionEstimator(max_epochs=50, seed=0).fit(s, v)
>>> int(pe.precision(np.array([[0.0], [0.9]])).argmax())
0
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pyro
import pyro.distributions as dist
import torch
from pyro import poutine

from bdi_ppl.checks import check_bool, check_int, check_number, check_optional_int, check_sizes
from bdi_ppl.models.nets import (
    ACTIVATIONS,
    BatchedMLP,
    NeuralModel,
    Scaler,
    activation_name,
    as_float_array,
    empty_guide,
    local_params,
    make_guide,
    numpy_mlp,
    numpy_mlp_single,
    single_input_weights,
    snapshot,
    std_floor,
    train_elbo,
)
from bdi_ppl.models.saving import load_as, register, save_model

__all__ = ["PrecisionEstimator"]

_LOGVAR_MIN, _LOGVAR_MAX = -14.0, 4.0  # log σ² bounds in scaled speed units (σ ∈ [9e-4, 7.4])


@register
class PrecisionEstimator(NeuralModel):
    """Heteroscedastic speed model ``V_λ`` and the precision ``Pre(s)`` of section 3.4.1.

    :param state_dim: the network's input dimension (``Q``, or ``len(input_dims)``); if None the network is
        built at the first ``fit``.
    :param hidden: hidden sizes (Table A.1: ``(64, 64)``).
    :param activation: ``"hardswish"`` (Table A.1), ``"tanh"`` or ``"relu"``.
    :param lr: Adam learning rate (Table A.1: 1e-3).
    :param weight_decay: Adam weight decay (Table A.1: 2.5e-3).
    :param batch_size: minibatch size (Table A.1: 100).
    :param max_epochs: epoch budget (early stopping with ``patience`` on the per-datum loss).
    :param patience: epochs without improvement before stopping.
    :param warmup_epochs: epochs of a first phase that fits μ with σ frozen at the speeds' standard
        deviation (a schedule, not a different objective: the joint NLL (3.2) is then minimised). It
        avoids the known failure of joint mean/variance NLL training where σ inflates before μ fits.
    :param warm_start: keep the weights of the previous fit instead of re-initialising.
    :param seed: seed of the model's ``torch.Generator``.
    :param input_dims: the state coordinates ``V_λ`` conditions on (``None``: all of them). States passed
        to :meth:`fit` and the prediction methods are always full states; the model picks these columns.
        Where the state holds the agent's own velocity (``aperture-v1``'s ``(x, y, v_x, v_y)``), the speed
        target ``||Δs^pos||²`` is nearly a function of that velocity, and ``V_λ(v | s)`` on the full state
        reads the speed back from it instead of learning where the demonstrator slows down: pass the
        position dims (README, "Chapter 3 on aperture-v1").
    :param input_std_floor: a floor (state units) on the standardisation scale of each varying input column
        (:class:`~bdi_ppl.models.scaling.Scaler`; the policy's ``input_std_floor``); 0: plain standardisation.
    """

    def __init__(
        self,
        state_dim: int | None = None,
        hidden: Sequence[int] = (64, 64),
        activation: str = "hardswish",
        lr: float = 1e-3,
        weight_decay: float = 2.5e-3,
        batch_size: int = 100,
        max_epochs: int = 400,
        patience: int = 40,
        warmup_epochs: int = 20,
        warm_start: bool = False,
        seed: int = 0,
        input_dims: Sequence[int] | None = None,
        input_std_floor: float = 0.0,
    ):
        super().__init__(seed)
        self.input_std_floor = std_floor(input_std_floor)
        state_dim = check_optional_int("state_dim", state_dim)
        if input_dims is not None:
            ok = isinstance(input_dims, (list, tuple)) and all(isinstance(i, (int, np.integer))
                                                                and not isinstance(i, bool) for i in input_dims)
            if not ok or not input_dims or min(input_dims) < 0 or len(set(input_dims)) != len(input_dims):
                raise ValueError(f"input_dims must be None or a list of distinct non-negative indices; "
                                 f"got {input_dims!r}")
            input_dims = tuple(int(i) for i in input_dims)
            if state_dim is not None and state_dim != len(input_dims):
                raise ValueError(f"state_dim ({state_dim}) must equal len(input_dims) ({len(input_dims)})")
        self.input_dims = input_dims
        self._full_dim: int | None = state_dim if input_dims is None else None
        self.hidden, self.activation = check_sizes("hidden", hidden), activation_name(activation)
        self.lr = check_number("lr", lr, low=0.0, low_open=True)
        self.weight_decay = check_number("weight_decay", weight_decay, low=0.0)
        self.batch_size, self.max_epochs = check_int("batch_size", batch_size), check_int("max_epochs", max_epochs)
        self.patience, self.warm_start = check_int("patience", patience), check_bool("warm_start", warm_start)
        self.state_dim = state_dim
        self.warmup_epochs = check_int("warmup_epochs", warmup_epochs, minimum=0)
        self._frozen_sigma: float | None = None
        self.x_scaler: Scaler | None = None
        self.v_scale: float = 1.0
        if state_dim is not None:
            with local_params():
                self.net = BatchedMLP(2, state_dim, 1, self.hidden, activation, self._generator())

    # ------------------------------------------------------------------ the Pyro model
    def _heads(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu = torch.sigmoid(out[0, :, 0])
        if self._frozen_sigma is not None:  # mean warm-up phase: σ held at the data's std
            return mu, torch.full_like(mu, self._frozen_sigma)
        sigma = torch.exp(0.5 * out[1, :, 0].clamp(_LOGVAR_MIN, _LOGVAR_MAX))
        return mu, sigma

    def forward(self, x: torch.Tensor, v: torch.Tensor | None = None, n_total: int | None = None):
        """Generative program: ``v_n ~ N(μ(x_n), σ²(x_n))`` for standardised states ``x [B, Q]`` and
        scaled speeds ``v [B]``; the plate is scaled by ``n_total / B`` for minibatches."""
        mu, sigma = self._heads(self.net(x))
        b = x.shape[0]
        with pyro.plate("data", b), poutine.scale(scale=(n_total or b) / b):
            return pyro.sample("v", dist.Normal(mu, sigma), obs=v)

    def _nll(self, x: torch.Tensor, v: torch.Tensor, n_total: int) -> torch.Tensor:
        """Plain-torch ``−log p(v | x) / n_total`` of :meth:`forward` on a minibatch (same value as
        ``Trace_ELBO`` with the empty guide, up to float rounding)."""
        mu, sigma = self._heads(self.net.raw_forward(x))
        lp = -torch.log(sigma) - 0.5 * ((v - mu) / sigma) ** 2 - 0.5 * math.log(2 * math.pi)
        return -lp.sum() / x.shape[0]

    # ------------------------------------------------------------------ fitting
    def fit(self, states: np.ndarray, speeds: np.ndarray) -> PrecisionEstimator:
        """Fit (3.3) on ``states [N, Q]`` and demonstrator speeds ``speeds [N]`` (≥ 0).

        :returns: ``self``; ``self.fit_report`` holds epochs, final loss and seconds.
        """
        s = self._select(as_float_array("states", states, 2, self._full_dim), fitting=True)
        v = as_float_array("speeds", speeds, 1)
        if v.shape[0] != s.shape[0]:
            raise ValueError(f"speeds has {v.shape[0]} entries but states has {s.shape[0]} rows")
        if np.any(v < 0):
            raise ValueError("speeds must be non-negative")
        with local_params():
            if not hasattr(self, "net"):
                self.state_dim = s.shape[1]
                self.net = BatchedMLP(2, self.state_dim, 1, self.hidden, self.activation, self._generator())
            g = self._generator(1)
            self.x_scaler = Scaler.fit(s, self.input_std_floor)
            self.v_scale = float(v.max()) if v.max() > 0 else 1.0
            vs = v / self.v_scale
            if not self.warm_start:
                self._reinit(self.net, g)
                self._init_output_bias(float(np.clip(vs.mean(), 1e-3, 1 - 1e-3)), float(vs.var()))
            x = torch.as_tensor(self.x_scaler.transform(s), dtype=torch.float32)
            vt = torch.as_tensor(vs, dtype=torch.float32)
            n = x.shape[0]
            self._set_guide(make_guide(self, x[:2], vt[:2], n, generator=g))
            batches = lambda: ((x[i], vt[i], n) for i in self._batches(n, self.batch_size, g))  # noqa: E731
            fast = self._nll if self._guide is empty_guide else None
            kw = dict(n_total=n, lr=self.lr, fast_loss=fast, batch_scale=float(min(self.batch_size, n)))
            try:  # warm-up without weight decay, so the (gradient-free) σ head is left untouched
                if self.warmup_epochs:
                    self._frozen_sigma = float(max(vs.std(), 1e-3))
                    train_elbo(self, self._guide, batches, max_epochs=self.warmup_epochs, patience=10**9,
                               weight_decay=0.0, **kw)
            finally:
                self._frozen_sigma = None
            self.fit_report = train_elbo(self, self._guide, batches, max_epochs=self.max_epochs,
                                         patience=self.patience, weight_decay=self.weight_decay, **kw)
            self._weights = snapshot(self.net, self._guide)
        self._derive()
        return self

    # keeping a fitted model (bdi_ppl.models.saving: versioned, tensors only)
    save = save_model  # save(path) -> path
    load = classmethod(load_as)  # load(path) -> the fitted model saved there

    #: what a fit determines, besides the network's parameters (:func:`bdi_ppl.models.saving.save_model` keeps these)
    _FITTED = ("fit_report", "_weights", "_full_dim", "state_dim", "_frozen_sigma", "x_scaler", "v_scale")
    _DERIVED = ("_dense", "_phi")  # computed from the fitted weights by _derive

    def _derive(self) -> None:
        """The one-state path's dense weights and activation, from the fitted weights."""
        self._dense = single_input_weights(self._weights)
        self._phi = ACTIVATIONS[self.net.activation][1]

    def _select(self, s: np.ndarray, fitting: bool = False) -> np.ndarray:
        """The ``input_dims`` columns of full states ``s [N, Q]`` (all of them if ``input_dims`` is None)."""
        if fitting:
            if self.input_dims is not None and max(self.input_dims) >= s.shape[1]:
                raise ValueError(f"input_dims {self.input_dims} out of range for states with {s.shape[1]} columns")
            self._full_dim = s.shape[1]
        return s if self.input_dims is None else s[..., list(self.input_dims)]

    def _init_output_bias(self, mean: float, var: float) -> None:
        """Start at the data: ``sigmoid(b_μ) = mean(v)``, ``b_logσ² = log var(v)`` (scaled units)."""
        bias = self.net.layers[-1]._parameters.get("bias")
        if bias is not None:
            with torch.no_grad():
                bias[0].fill_(math.log(mean / (1 - mean)))
                bias[1].fill_(math.log(max(var, 1e-6)))

    # ------------------------------------------------------------------ prediction
    def speed(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(μ_λ(s), σ_λ(s))`` in original speed units, each ``[N]``."""
        self._check_fitted()
        s = self._select(as_float_array("states", states, 2, self._full_dim))
        out = numpy_mlp(self._weights, self.net.activation, self.x_scaler.transform(s))
        mu = 1.0 / (1.0 + np.exp(-out[0, :, 0]))
        sigma = np.exp(0.5 * np.clip(out[1, :, 0], _LOGVAR_MIN, _LOGVAR_MAX))
        return mu * self.v_scale, sigma * self.v_scale

    def precision_one(self, state: np.ndarray, kind: str = "ucb") -> float:
        """:meth:`precision` at one state ``[Q]`` as a float (per-step gating, no batching overhead)."""
        self._check_fitted()
        if kind not in ("mu", "ucb"):
            raise ValueError(f"kind must be 'mu' or 'ucb'; got {kind!r}")
        x = np.asarray(state, dtype=np.float64)
        if x.shape != (self._full_dim,):
            raise ValueError(f"state must have shape ({self._full_dim},); got {x.shape}")
        x = self._select(x)
        out = numpy_mlp_single(self._dense, self._phi, self.x_scaler.transform(x))[:, 0]
        mu = self.v_scale / (1.0 + math.exp(-out[0]))
        if kind == "mu":
            return 1.0 / mu
        return 1.0 / (mu + self.v_scale * math.exp(0.5 * min(max(out[1], _LOGVAR_MIN), _LOGVAR_MAX)))

    def precision(self, states: np.ndarray, kind: str = "ucb") -> np.ndarray:
        """``Pre^μ(s) = 1/μ(s)`` (``kind="mu"``) or ``Pre^UCB(s) = 1/(μ(s) + σ(s))`` (``"ucb"``), ``[N]``."""
        if kind not in ("mu", "ucb"):
            raise ValueError(f"kind must be 'mu' or 'ucb'; got {kind!r}")
        mu, sigma = self.speed(states)
        return 1.0 / (mu if kind == "mu" else mu + sigma)

    def to_inference_data(self, states: np.ndarray, speeds: np.ndarray, num_samples: int = 100, chains: int = 4,
                          seed: int | None = None, weights: bool = False):
        """An ``arviz.InferenceData`` of the fitted speed model at ``states`` with observed ``speeds``
        (point-estimate weights: see :func:`bdi_ppl.models.arviz_export.precision_inference_data`);
        ``seed`` defaults to the model's."""
        from bdi_ppl.models.arviz_export import precision_inference_data

        return precision_inference_data(self, states, speeds, num_samples=num_samples, chains=chains,
                                        seed=self.seed if seed is None else seed, weights=weights)
