"""CVAE-BC: a conditional VAE policy (thesis section 4.4 comparison; Table C.5).

Generative model (``Z = 5`` latent dimensions, standardised actions)

.. math::  z_n \\sim \\mathcal N(0, I_Z), \\qquad
           a_n \\mid s_n, z_n \\sim \\mathcal N(f_\\theta(s_n, z_n), \\operatorname{diag}\\, \\sigma_a^2)

and amortised guide ``q_φ(z | s, a) = N(μ_φ(s, a), diag σ_φ²(s, a))``, a genuine Pyro model / guide
pair trained by SVI on ``TraceMeanField_ELBO`` (analytic KL). ``f_θ`` and the encoder are 2 × 64 ReLU
MLPs (Table C.5: Adam lr 1e-3, weight decay 1e-5, minibatch 64); ``σ_a`` is a learned per-dimension
observation scale (floored at 1e-3), which lets the decoder use ``z`` to separate modes instead of
averaging them.

**A policy that commits to one mode per episode.** :meth:`CVAEPolicy.reset` draws one latent
``z ~ N(0, I)`` per episode and :meth:`CVAEPolicy.act` decodes ``f_θ(s, z)`` with it, so a multi-modal
demonstrator (pass left *or* right of an obstacle) is imitated by choosing one branch for the whole
episode rather than averaging branches or switching between them at every step.
:meth:`CVAEPolicy.predict` gives the mean and variance of ``f_θ(s, z)`` over ``num_samples`` prior
draws (fixed per model, so repeated calls agree); the observation noise ``σ_a²`` is not included
(``noise_variance`` holds it).

Randomness: weights, minibatches and the ELBO's reparameterised samples are seeded (the SVI loop runs
under ``torch.random.fork_rng`` seeded from the model's generator; the global RNG is restored).
Unlike the other models, priors on the CVAE's weights are not supported by its guide (the encoder is
the guide).

>>> import numpy as np
>>> s = np.linspace(-1, 1, 64)[:, None]
>>> pi = CVAEPolicy(max_epochs=5, seed=0).fit(s, s)
>>> pi.reset(np.random.default_rng(0)); pi.act(np.array([0.0])).shape
(1,)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pyro
import pyro.distributions as dist
import torch
from pyro import poutine
from pyro.infer import TraceMeanField_ELBO
from pyro.nn import pyro_method

from bdi_ppl.checks import check_bool, check_int, check_number, check_sizes
from bdi_ppl.models.nets import (
    ACTIVATIONS,
    BatchedMLP,
    NeuralModel,
    Scaler,
    activation_name,
    as_float_array,
    local_params,
    numpy_mlp,
    numpy_mlp_single,
    snapshot,
    train_elbo,
)

__all__ = ["CVAEPolicy"]

_LOG_MIN_SCALE = math.log(1e-3)


class CVAEPolicy(NeuralModel):
    """Conditional-VAE policy ``p(a | s) = ∫ p(a | s, z) p(z) dz``.

    :param latent_dim: ``Z`` (Table C.5: 5).
    :param hidden: hidden sizes of decoder and encoder (Table C.5: ``(64, 64)``).
    :param activation: ``"relu"`` (Table C.5).
    :param lr: Adam learning rate (1e-3).
    :param weight_decay: Adam weight decay (1e-5).
    :param batch_size: minibatch (64).
    :param max_epochs: epoch budget (early stopping with ``patience``).
    :param patience: epochs without improvement before stopping.
    :param num_samples: latent draws used by :meth:`predict`.
    :param kl_warmup_epochs: KL annealing: the KL term of the ELBO is weighted by
        ``min(1, epoch / kl_warmup_epochs)`` (the full ELBO afterwards; early stopping only after it).
        Without it the decoder falls into the posterior-collapse optimum that averages the modes.
    :param fast: train on the plain-torch copy of the ``TraceMeanField_ELBO`` estimator
        (:meth:`_elbo_fast`, same value for the same draw, ~5× faster) instead of Pyro's.
    :param seed: seed of the model's generators.
    """

    def __init__(
        self,
        latent_dim: int = 5,
        hidden: Sequence[int] = (64, 64),
        activation: str = "relu",
        lr: float = 1e-3,
        weight_decay: float = 1e-5,
        batch_size: int = 64,
        max_epochs: int = 200,
        patience: int = 30,
        num_samples: int = 64,
        kl_warmup_epochs: int = 40,
        fast: bool = True,
        seed: int = 0,
    ):
        super().__init__(seed)
        self.latent_dim, self.hidden = check_int("latent_dim", latent_dim), check_sizes("hidden", hidden)
        self.activation = activation_name(activation)
        self.lr = check_number("lr", lr, low=0.0, low_open=True)
        self.weight_decay = check_number("weight_decay", weight_decay, low=0.0)
        self.batch_size, self.max_epochs = check_int("batch_size", batch_size), check_int("max_epochs", max_epochs)
        self.patience, self.num_samples = check_int("patience", patience), check_int("num_samples", num_samples)
        self.state_dim: int | None = None
        self.action_dim: int | None = None
        self.x_scaler: Scaler | None = None
        self.y_scaler: Scaler | None = None
        self.kl_warmup_epochs = check_int("kl_warmup_epochs", kl_warmup_epochs, minimum=0)
        self.fast = check_bool("fast", fast)
        self._kl_weight = 1.0
        self.z: np.ndarray = np.zeros(self.latent_dim)
        self._episode_rng = np.random.default_rng(self.seed)

    # ------------------------------------------------------------------ model and guide
    def _obs_scale(self) -> torch.Tensor:
        return torch.exp(self.log_obs_scale.clamp(min=_LOG_MIN_SCALE))

    def forward(self, x: torch.Tensor, a: torch.Tensor | None = None, n_total: int | None = None):
        """``z ~ N(0, I)``, ``a ~ N(f_θ(x, z), σ_a²)`` for standardised ``x [B, Q]``, ``a [B, D]``."""
        b = x.shape[0]
        with pyro.plate("data", b), poutine.scale(scale=(n_total or b) / b):
            with poutine.scale(scale=self._kl_weight):
                z = pyro.sample("z", dist.Normal(x.new_zeros(b, self.latent_dim), 1.0).to_event(1))
            loc = self.decoder(torch.cat([x, z], dim=-1))[0]
            return pyro.sample("a", dist.Normal(loc, self._obs_scale()).to_event(1), obs=a)

    @pyro_method
    def guide(self, x: torch.Tensor, a: torch.Tensor | None = None, n_total: int | None = None):
        """``q_φ(z | s, a) = N(μ_φ, σ_φ²)`` from the encoder on ``[x, a]``."""
        b = x.shape[0]
        loc, log_scale = self._encode(self.encoder(torch.cat([x, a], dim=-1)))
        with pyro.plate("data", b), poutine.scale(scale=(n_total or b) / b), poutine.scale(scale=self._kl_weight):
            return pyro.sample("z", dist.Normal(loc, torch.exp(log_scale)).to_event(1))

    def _encode(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = out[0]
        return out[:, : self.latent_dim], out[:, self.latent_dim :].clamp(-10.0, 3.0)

    def _elbo_fast(self, x: torch.Tensor, a: torch.Tensor, n_total: int) -> torch.Tensor:
        """Plain-torch ``−ELBO / n_total`` with the estimator of ``TraceMeanField_ELBO`` (one
        reparameterised draw ``z = μ + σ ε`` from the guide, analytic ``KL(q ‖ N(0, I))``)."""
        loc, log_scale = self._encode(self.encoder.raw_forward(torch.cat([x, a], dim=-1)))
        scale = torch.exp(log_scale)
        z = torch.distributions.Normal(loc, scale).rsample()
        dec = self.decoder.raw_forward(torch.cat([x, z], dim=-1))[0]
        obs = self._obs_scale()
        loglik = (-torch.log(obs) - 0.5 * ((a - dec) / obs) ** 2 - 0.5 * math.log(2 * math.pi)).sum(-1)
        kl = (0.5 * (loc**2 + scale**2 - 1.0) - log_scale).sum(-1)
        return -(loglik - self._kl_weight * kl).sum() / x.shape[0]

    # ------------------------------------------------------------------ fitting
    def fit(self, states: np.ndarray, actions: np.ndarray) -> CVAEPolicy:
        """Maximise the ELBO on ``states [N, Q]``, ``actions [N, D]``; returns ``self``."""
        s = as_float_array("states", states, 2, self.state_dim)
        a = as_float_array("actions", actions, 2, self.action_dim)
        if a.shape[0] != s.shape[0]:
            raise ValueError(f"actions has {a.shape[0]} rows but states has {s.shape[0]}")
        with local_params():
            if not hasattr(self, "decoder"):
                self.state_dim, self.action_dim = s.shape[1], a.shape[1]
                g0 = self._generator()
                q, d, z = self.state_dim, self.action_dim, self.latent_dim
                self.decoder = BatchedMLP(1, q + z, d, self.hidden, self.activation, g0)
                self.encoder = BatchedMLP(1, q + d, 2 * z, self.hidden, self.activation, g0)
                self.log_obs_scale = torch.nn.Parameter(torch.zeros(d))
            g = self._generator(1)
            self._reinit(self, g)
            with torch.no_grad():
                self.log_obs_scale.zero_()
            self.x_scaler, self.y_scaler = Scaler.fit(s), Scaler.fit(a)
            x = torch.as_tensor(self.x_scaler.transform(s), dtype=torch.float32)
            y = torch.as_tensor(self.y_scaler.transform(a), dtype=torch.float32)
            n = x.shape[0]
            batches = lambda: ((x[i], y[i], n) for i in self._batches(n, self.batch_size, g))  # noqa: E731
            w = self.kl_warmup_epochs
            anneal = lambda ep: setattr(self, "_kl_weight", min(1.0, ep / w) if w else 1.0)  # noqa: E731
            try:
                with torch.random.fork_rng(devices=[]):
                    torch.manual_seed(int(torch.randint(0, 2**62, (1,), generator=g)))
                    self.fit_report = train_elbo(
                        self, self.guide, batches, n_total=n, lr=self.lr, weight_decay=self.weight_decay,
                        max_epochs=max(self.max_epochs, w + 1), patience=self.patience,
                        elbo=TraceMeanField_ELBO(), fast_loss=self._elbo_fast if self.fast else None,
                        on_epoch=anneal, min_epochs=w)
            finally:
                self._kl_weight = 1.0
            self._weights = snapshot(self.decoder, None)
            self.noise_variance = self.y_scaler.inverse_var(self._obs_scale().detach().double().numpy() ** 2)
        self._episode_rng = np.random.default_rng(self.seed)
        self._prior_draws = np.random.default_rng([self.seed, 1]).standard_normal(
            (self.num_samples, self.latent_dim))
        self.reset()
        return self

    # ------------------------------------------------------------------ the Policy protocol
    def decode(self, states: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``f_θ(s, z)`` in original units: ``states [N, Q]`` with ``z [Z]`` or ``z [M, Z]`` →
        ``[N, D]`` or ``[M, N, D]``."""
        self._check_fitted()
        s = as_float_array("states", states, 2, self.state_dim)
        z = np.asarray(z, dtype=np.float64)
        if z.shape[-1] != self.latent_dim or z.ndim not in (1, 2):
            raise ValueError(f"z must be [Z] or [M, Z] with Z = {self.latent_dim}; got {z.shape}")
        xs = self.x_scaler.transform(s)
        zz = np.broadcast_to(z[..., None, :], (*z.shape[:-1], s.shape[0], self.latent_dim))
        xx = np.broadcast_to(xs, (*z.shape[:-1], *xs.shape))
        out = numpy_mlp(self._weights, self.decoder.activation, np.concatenate([xx, zz], axis=-1))
        out = out[0] if z.ndim == 1 else out  # [N, D] or [M, N, D]
        return self.y_scaler.inverse(out)

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Draw this episode's latent ``z ~ N(0, I)`` from ``rng`` (or the model's own generator)."""
        g = self._episode_rng if rng is None else rng
        self.z = g.standard_normal(self.latent_dim)
        if self._weights is not None:  # fold z into the first layer's bias for a cheap act
            (w0, b0), rest = self._weights[0], self._weights[1:]
            q = self.state_dim
            self._act_cache = (self.x_scaler.mean, self.x_scaler.std, self.y_scaler.mean, self.y_scaler.std,
                               [(w0[0, :q], (self.z @ w0[0, q:] + b0[0, 0])), *rest],
                               ACTIVATIONS[self.decoder.activation][1])

    def act(self, state: np.ndarray) -> np.ndarray:
        """``f_θ(s, z_episode)`` ``[D]`` for one state ``[Q]``."""
        if self._weights is None:
            self._check_fitted()
        xm, xs, ym, ys, dense, phi = self._act_cache
        x = np.asarray(state, dtype=np.float64)
        if x.shape != xm.shape:
            raise ValueError(f"state must have shape {xm.shape}; got {x.shape}")
        return numpy_mlp_single(dense, phi, (x - xm) / xs)[0] * ys + ym

    def predict(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance ``[N, D]`` of ``f_θ(s, z)`` over ``num_samples`` fixed prior draws."""
        self._check_fitted()
        out = self.decode(states, self._prior_draws)  # [M, N, D]
        return out.mean(axis=0), out.var(axis=0)
