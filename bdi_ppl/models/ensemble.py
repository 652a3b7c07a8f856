"""Ensemble policy ``π_θ`` with epistemic uncertainty ``σ²_θ(s)`` (thesis section 3.4.2, Table A.1/A.2).

``H`` heads (default 5 MLPs of 2 × 64 Hardswish, identity output) live in one
:class:`~bdi_ppl.models.nets.BatchedMLP` and are evaluated as one batched computation. Each head
``h`` is trained by BC (2.3) on its own bootstrap resample of the data (``bootstrap=True``, as in
EnsembleDAgger / ThriftyDAgger; with ``bootstrap=False`` on its own shuffle of the full data) and
from its own random initialisation. The generative program is

.. math::  a_n \\mid s_n, h \\sim \\mathcal{N}(f_h(s_n), \\tfrac12 I) \\quad\\Rightarrow\\quad
           -\\log p = \\|a_n - f_h(s_n)\\|_2^2 + \\text{const}

(in standardised action units), so maximum likelihood is the squared-error BC objective (2.2)–(2.3),
averaged over each minibatch. The policy's action is the head mean and

.. math::  \\sigma^2_\\theta(s) = \\frac1D \\sum_{d=1}^D \\operatorname{Var}_h[f_{h,d}(s)]

(:meth:`EnsemblePolicy.uncertainty`, original action units²); :meth:`~EnsemblePolicy.predict` returns
the per-dimension across-head variance. States and actions are standardised inside the model
(``x_scaler``, ``y_scaler``).

**Constant action dimensions** (``constant_actions="exact"``, the default): an action dimension that every
training pair holds at one value (an expert that never rotates the tool, ``ur5e_ring_threading_sim``'s ω_y, ω_z) is
predicted as exactly that value, with zero across-head variance. That is the maximum-likelihood fit of the model
above (the targets' variance is 0), which a finite gradient fit only approaches: a residual of 10⁻³ rad/s turns the
tool by 10⁻² rad in 200 steps, and the joint angles then leave the three-dimensional manifold the demonstrations lie
on, along directions with ≈ 10⁻⁴ of the training spread, where the heads extrapolate freely (README, "Figure 3.7 …
constant action dimensions"). ``"fit"`` fits those dimensions like the others (before 2026-12-22).

**Two-valued action dimensions** (``binary_actions="threshold"``, the default): an action dimension whose training
values are exactly two, ``lo < hi`` (a gripper commanded open or closed), is still regressed, but the action
(:meth:`~BatchedPolicy.act`, the mean of :meth:`~BatchedPolicy.predict`) is the nearer of the two: ``hi`` where the
head mean exceeds ``(lo + hi) / 2``. The regression estimates ``E[a | s] = lo + (hi − lo) P(hi | s)``, so that is the
more probable command, the Bayes action under 0–1 loss, where a regressed value in between commands neither (on
``ur5e_ring_threading_sim`` a half-shut gripper hovering short of the tab; README, "Figure 3.7 … two-valued
gripper"). The across-head variance (σ²_θ) and :meth:`~BatchedPolicy.heads_predict` keep the regressed values.
``"fit"`` executes the regressed value (before 2026-12-22).

**An input-scale floor** (``input_std_floor``, state units; 0 by default, 0.01 in the chapter-3 registry): states are
standardised with each varying column's scale floored, ``std ← max(std, input_std_floor)``
(:class:`~bdi_ppl.models.scaling.Scaler`). The UR5e's wrist joint (``state[4]``) is held at −π/2 by the orientation
control, with a spread of ≈ 10⁻⁴ rad over the demonstrations; standardised plainly, the 1.5–3.4 mrad it drifted when
a learned policy drove the arm (shaft reach v1) were inputs 15–34 spreads out, where the heads extrapolate (README,
"Chapter 3 on the simulated robot tasks", "With an input-scale floor").

**Early stopping on held-out demonstrations** (``validation``, a fraction; 0 by default: the training loss's
plateau rule of :func:`~bdi_ppl.models.nets.train_elbo`): each head holds out its own random whole demonstrations
(``fit(..., groups=demos.episode)``; the rows of one demonstration are correlated, so random rows would hold out
near-copies of training rows), drawn in a seeded random order until they hold at least that fraction of the rows, and
never all of them; it trains (bootstrap or not) on the rest. A fit stops when no head's squared error on its
held-out rows has improved for ``patience`` epochs, and each head keeps the weights of its own best held-out epoch.
Across the ensemble every demonstration is trained on by most heads; a single network (BC) trains on the rest only.

**More heads for the variance than for the action** (``act_heads``; ``None``, all, by default): with
``heads = H`` and ``act_heads = K < H`` the action is the mean of the first ``K`` heads (a ``K``-head ensemble's
policy) and ``σ²_θ`` the across-head variance of all ``H``. Heads are exchangeable, so both estimate the same
quantities; five heads give ``σ²_θ`` a relative spread of ≈ 70 % (a 4-degree-of-freedom sample variance), which decides
where DP-OnIL's gate (3.5) hands over on some fit seeds (docs/changelog.md, 2026-12-25, "the gate's timing").

**Signal-dependent action noise** (``action_noise="speed"``; ``"constant"``, the model above, by default): the
demonstrator's speed mean and variance fall together where the task is narrow (section 3.4.1), so each action's
noise can be modelled as growing with its speed, ``a_n ~ N(f(s_n), ½ I / w_n)`` with the relative precision
``w_n ∝ 1 / (‖ã_n‖² + c²)`` (``ã_n``: the action divided by each varying, non-two-valued dimension's spread;
``c = noise_floor ×`` the median ``‖ã‖``; ``w`` scaled to mean 1), which weights the slow, careful actions more. The
likelihood's ``θ``-free normaliser is taken back out, so the loss keeps the constant model's scale. Measured on the
refits of the chapter-3 studies' final data it does not make a fit a function of its data and lowers most pairs'
success (docs/changelog.md, 2026-12-25, "signal-dependent action noise"), so it is not the registry's default.

**Full-batch L-BFGS** (``optimizer="lbfgs"``; Table A.1's minibatch ``"adam"`` by default): each head is fitted on
its own rows by L-BFGS (:func:`~bdi_ppl.models.training.train_lbfgs`) to a stationary point of the same objective, in
at most ``max_epochs`` iterations (``lr``, ``batch_size``, ``patience`` unused). On 18 chapter-3 pairs' final data,
refitted with six fit seeds each, 2,000 iterations raised 14 pairs' mean success (87 % against 67 %), but 10 pairs
still spread by more than 20 points (docs/changelog.md, 2026-12-25, "full-batch L-BFGS").

>>> import numpy as np
>>> s = np.linspace(-1, 1, 100)[:, None]; a = np.sin(3 * s)
>>> pi = EnsemblePolicy(max_epochs=20, seed=0).fit(s, a)
>>> pi.act(np.array([0.5])).shape, pi.uncertainty(s).shape
((1,), (100,))
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np
import pyro
import pyro.distributions as dist
import torch
from pyro import poutine

from bdi_ppl.checks import check_bool, check_choice, check_int, check_number, check_sizes
from bdi_ppl.models.nets import (
    ACTIVATIONS,
    CONSTANT_STD,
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
from bdi_ppl.models.training import train_lbfgs

__all__ = ["ACTION_NOISE", "BINARY_ACTIONS", "CONSTANT_ACTIONS", "OPTIMIZERS", "BatchedPolicy", "EnsemblePolicy",
           "two_valued"]

#: ``constant_actions`` values (:class:`BatchedPolicy`); an action dimension whose training std is below
#: :data:`~bdi_ppl.models.scaling.CONSTANT_STD` (below which :class:`~bdi_ppl.models.scaling.Scaler` does not scale) is
#: constant.
CONSTANT_ACTIONS = ("exact", "fit")
#: ``binary_actions`` values (:class:`BatchedPolicy`)
BINARY_ACTIONS = ("threshold", "fit")
#: ``action_noise`` values (:class:`BatchedPolicy`)
ACTION_NOISE = ("constant", "speed")
#: ``optimizer`` values (:class:`BatchedPolicy`)
OPTIMIZERS = ("adam", "lbfgs")


def two_valued(actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The dimensions of ``actions [N, D]`` that take exactly two values, with the lower and the higher value:
    ``(dims [k], lo [k], hi [k])``."""
    dims, lo, hi = [], [], []
    for d in range(actions.shape[1]):
        values = np.unique(actions[:, d])
        if values.size == 2:
            dims.append(d)
            lo.append(values[0])
            hi.append(values[1])
    return np.array(dims, dtype=int), np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
_OBS_SCALE = math.sqrt(0.5)  # N(f, ½) ⇒ −log p = squared error + const
_LOG_NORM = math.log(_OBS_SCALE) + 0.5 * math.log(2 * math.pi)


class BatchedPolicy(NeuralModel):
    """A policy of ``heads`` batched regression MLPs (base of :class:`EnsemblePolicy` and
    :class:`~bdi_ppl.models.mlp.MLPPolicy`). See the module docstring for the model.

    :param heads: number of heads ``H``.
    :param hidden: hidden sizes.
    :param activation: ``"hardswish"``, ``"tanh"`` or ``"relu"``.
    :param lr: Adam learning rate.
    :param weight_decay: Adam weight decay (L2, on the per-datum mean loss).
    :param batch_size: minibatch size.
    :param max_epochs: epoch budget (early stopping with ``patience``).
    :param patience: epochs without improvement before stopping.
    :param bootstrap: each head trains on its own bootstrap resample (else on a reshuffle of all data).
    :param warm_start: start from the previous fit's weights and scalers (its function), not a fresh initialisation.
    :param seed: seed of the model's ``torch.Generator``.
    :param constant_actions: ``"exact"``: an action dimension constant in the training data is predicted as that
        constant (module docstring); ``"fit"``: fitted like the others.
    :param binary_actions: ``"threshold"``: an action dimension with two training values acts as the nearer of them
        (module docstring); ``"fit"``: acts as its regressed value.
    :param input_std_floor: a floor (state units) on the standardisation scale of each varying state column
        (:class:`~bdi_ppl.models.scaling.Scaler`; module docstring); 0: plain standardisation.
    :param validation: the fraction of the rows each head holds out as whole demonstrations (``fit``'s
        ``groups``) for early stopping with its best held-out weights restored (module docstring); 0: no held-out
        data, the training loss's plateau rule.
    :param action_noise: ``"constant"``: ``a ~ N(f(s), ½ I)``, the squared-error BC objective (2.2)–(2.3);
        ``"speed"``: signal-dependent noise, each demonstrated action's variance growing with its speed (module
        docstring).
    :param noise_floor: with ``action_noise="speed"``, the speed (a fraction of the median demonstrated speed) below
        which an action's noise stops shrinking.
    :param act_heads: the action is the mean of the first ``act_heads`` heads (``None``: of all); the across-head
        variance ``σ²_θ`` is always over all ``heads`` (module docstring).
    :param optimizer: ``"adam"``: minibatch Adam (``lr``, ``batch_size``) with the epoch loss's plateau rule
        (``patience``) or held-out stopping; ``"lbfgs"``: full-batch L-BFGS on every head's own rows (bootstrap or
        not) to a stationary point of the same objective, at most ``max_epochs`` iterations
        (:func:`~bdi_ppl.models.training.train_lbfgs`; no ``lr``, ``batch_size`` or ``patience``; module docstring).
    """

    def __init__(
        self,
        heads: int,
        hidden: Sequence[int],
        activation: str,
        lr: float,
        weight_decay: float,
        batch_size: int,
        max_epochs: int,
        patience: int,
        bootstrap: bool,
        warm_start: bool = False,
        seed: int = 0,
        constant_actions: str = "exact",
        binary_actions: str = "threshold",
        input_std_floor: float = 0.0,
        validation: float = 0.0,
        action_noise: str = "constant",
        noise_floor: float = 0.25,
        act_heads: int | None = None,
        optimizer: str = "adam",
    ):
        super().__init__(seed)
        self.optimizer = check_choice("optimizer", optimizer, OPTIMIZERS)
        self.action_noise = check_choice("action_noise", action_noise, ACTION_NOISE)
        self.noise_floor = check_number("noise_floor", noise_floor, low=0.0, low_open=True)
        self.validation = check_number("validation", validation, low=0.0, high=1.0, high_open=True)
        self.input_std_floor = std_floor(input_std_floor)
        self.constant_actions = check_choice("constant_actions", constant_actions, CONSTANT_ACTIONS)
        self.binary_actions = check_choice("binary_actions", binary_actions, BINARY_ACTIONS)
        self.heads, self.hidden = check_int("heads", heads), check_sizes("hidden", hidden)
        if act_heads is not None and not 1 <= check_int("act_heads", act_heads) <= self.heads:
            raise ValueError(f"act_heads must be between 1 and heads={self.heads}; got {act_heads}")
        self.act_heads = act_heads
        self.activation = activation_name(activation)
        self.lr = check_number("lr", lr, low=0.0, low_open=True)
        self.weight_decay = check_number("weight_decay", weight_decay, low=0.0)
        self.batch_size, self.max_epochs = check_int("batch_size", batch_size), check_int("max_epochs", max_epochs)
        self.patience = check_int("patience", patience)
        self.bootstrap, self.warm_start = check_bool("bootstrap", bootstrap), check_bool("warm_start", warm_start)
        self._out_std: np.ndarray | None = None  # y_scaler.std, 0 on the pinned constant dimensions
        self._binary: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (dims, lo, hi); None: no such dim
        self.state_dim: int | None = None
        self.action_dim: int | None = None
        self.x_scaler: Scaler | None = None
        self.y_scaler: Scaler | None = None

    # ------------------------------------------------------------------ the Pyro model
    def forward(self, x: torch.Tensor, a: torch.Tensor | None = None, n_total: int | None = None,
                precision: torch.Tensor | None = None):
        """``a[h, b] ~ N(f_h(x[h, b]), ½ I / w[h, b])`` for standardised ``x [H, B, Q]``, ``a [H, B, D]`` and each
        action's relative precision ``w = precision [H, B]`` (module docstring; 1 without it:
        ``action_noise="constant"``). The likelihood's ``θ``-free normaliser ``−½ D log w`` is taken back out
        (a factor site), so that the loss keeps the constant model's scale and its epoch means do not vary with
        which actions a minibatch holds."""
        out = self.net(x)
        h, b = out.shape[0], out.shape[1]
        with pyro.plate("heads", h, dim=-2), pyro.plate("data", b, dim=-1), \
                poutine.scale(scale=(n_total or b) / b):
            if precision is None:
                return pyro.sample("a", dist.Normal(out, _OBS_SCALE).to_event(1), obs=a)
            pyro.factor("normaliser", -0.5 * out.shape[-1] * precision.log())
            return pyro.sample("a", dist.Normal(out, _OBS_SCALE * precision.rsqrt().unsqueeze(-1)).to_event(1),
                               obs=a)

    def _nll(self, x: torch.Tensor, a: torch.Tensor, n_total: int,
             precision: torch.Tensor | None = None) -> torch.Tensor:
        """Plain-torch ``−log p(a | x) / n_total`` of :meth:`forward` (equals ``Trace_ELBO`` / n)."""
        out = self.net.raw_forward(x)
        sq = ((a - out) ** 2).sum(-1)  # [H, B]
        return ((sq if precision is None else sq * precision) + out.shape[-1] * _LOG_NORM).sum() / x.shape[1]

    def _precision(self, a: np.ndarray) -> torch.Tensor | None:
        """``[N]`` relative precision ``w_n`` of each demonstrated action (``action_noise="speed"``, module
        docstring), mean 1; ``None`` for ``"constant"``."""
        if self.action_noise == "constant":
            return None
        binary = two_valued(a)[0]
        moving = (a.std(axis=0) >= CONSTANT_STD) & ~np.isin(np.arange(a.shape[1]), binary)
        if not moving.any():
            return None
        speed = np.linalg.norm(a[:, moving] / a[:, moving].std(axis=0), axis=1)
        floor = self.noise_floor * max(float(np.median(speed)), 1e-12)
        w = 1.0 / (speed**2 + floor**2)
        return torch.as_tensor(w / w.mean(), dtype=torch.float32)

    # ------------------------------------------------------------------ fitting
    def _head_indices(self, n: int, g: torch.Generator) -> torch.Tensor:
        if self.bootstrap and self.heads > 1:
            return torch.randint(0, n, (self.heads, n), generator=g)
        return torch.arange(n).expand(self.heads, n)

    def _epoch(self, x: torch.Tensor, a: torch.Tensor, base: torch.Tensor,
               g: torch.Generator, precision: torch.Tensor | None = None) -> Iterator[tuple]:
        n = base.shape[1]
        order = torch.argsort(torch.rand(base.shape, generator=g), dim=1)
        idx = torch.gather(base, 1, order)
        for k in range(0, n, self.batch_size):
            i = idx[:, k : k + self.batch_size]
            yield (x[i], a[i], n) if precision is None else (x[i], a[i], n, precision[i])

    def _held_out(self, groups: np.ndarray, g: torch.Generator) -> torch.Tensor:
        """``[H, N]`` bool: the rows each head holds out, whole groups drawn in a random order until they hold at
        least ``validation`` of the rows, never every group (module docstring)."""
        ids, inverse = np.unique(groups, return_inverse=True)
        if ids.size < 2:
            raise ValueError(f"validation={self.validation} holds out whole demonstrations, but groups holds "
                             f"{ids.size} demonstration; at least 2 are needed (or validation=0)")
        inverse = torch.as_tensor(inverse)
        sizes = torch.bincount(inverse, minlength=ids.size)
        want = self.validation * groups.shape[0]
        masks = []
        for _ in range(self.heads):
            order = torch.randperm(ids.size, generator=g)
            held = torch.cumsum(sizes[order], 0) - sizes[order] < want  # groups drawn until the fraction is met
            held[-1] = False if held.all() else held[-1]
            chosen = torch.zeros(ids.size, dtype=torch.bool)
            chosen[order[held]] = True
            masks.append(chosen[inverse])
        return torch.stack(masks)

    def _train_indices(self, held: torch.Tensor, g: torch.Generator) -> torch.Tensor:
        """``[H, M]`` row indices each head trains on with held-out rows ``held [H, N]``: a bootstrap resample of
        its own rows (``bootstrap``, more than one head), else its own rows topped up by random repeats of them,
        ``M`` the largest number of rows a head keeps."""
        rows = [torch.nonzero(~h).squeeze(1) for h in held]
        m = max(r.numel() for r in rows)
        out = []
        for r in rows:
            if self.bootstrap and self.heads > 1:
                out.append(r[torch.randint(0, r.numel(), (m,), generator=g)])
            else:
                out.append(torch.cat([r, r[torch.randint(0, r.numel(), (m - r.numel(),), generator=g)]]))
        return torch.stack(out)

    def _validation_loss(self, x: torch.Tensor, a: torch.Tensor, held: torch.Tensor,
                         precision: torch.Tensor | None = None):
        """``() -> [H]``: each head's mean squared error (standardised units, summed over action dimensions, each
        row weighted by its ``precision`` if given) on its held-out rows."""
        count = held.to(x.dtype).sum(1)
        w = held.to(x.dtype) if precision is None else held.to(x.dtype) * precision

        def loss() -> torch.Tensor:
            sq = ((a - self.net.raw_forward(x)) ** 2).sum(-1)  # [H, N]
            return (sq * w).sum(1) / count

        return loss

    def fit(self, states: np.ndarray, actions: np.ndarray, groups: np.ndarray | None = None) -> BatchedPolicy:
        """BC (2.3) of every head on ``states [N, Q]`` → ``actions [N, D]``; returns ``self``.

        :param groups: ``[N]`` demonstration id of each row (``Demonstrations.episode``); needed with
            ``validation`` > 0, which holds out whole demonstrations, and unused otherwise.
        """
        s = as_float_array("states", states, 2, self.state_dim)
        a = as_float_array("actions", actions, 2, self.action_dim)
        if a.shape[0] != s.shape[0]:
            raise ValueError(f"actions has {a.shape[0]} rows but states has {s.shape[0]}")
        if groups is not None:
            groups = np.asarray(groups)
            if groups.shape != (s.shape[0],):
                raise ValueError(f"groups must have shape ({s.shape[0]},) (one demonstration id per row); got "
                                 f"{groups.shape}")
        if self.validation > 0 and groups is None:
            raise ValueError(f"validation={self.validation} holds out whole demonstrations: pass groups (one "
                             f"demonstration id per row, e.g. demos.episode) to fit")
        with local_params():
            if not hasattr(self, "net"):
                self.state_dim, self.action_dim = s.shape[1], a.shape[1]
                self.net = BatchedMLP(self.heads, self.state_dim, self.action_dim, self.hidden,
                                      self.activation, self._generator())
            g = self._generator(1)
            if not self.warm_start:
                self._reinit(self.net, g)
            if not (self.warm_start and self.x_scaler is not None):  # a warm start keeps the function f(s)
                self.x_scaler, self.y_scaler = Scaler.fit(s, self.input_std_floor), Scaler.fit(a)
            x = torch.as_tensor(self.x_scaler.transform(s), dtype=torch.float32)
            y = torch.as_tensor(self.y_scaler.transform(a), dtype=torch.float32)
            n = x.shape[0]
            held = self._held_out(groups, g) if self.validation > 0 else None
            base = self._head_indices(n, g) if held is None else self._train_indices(held, g)
            w = self._precision(a)
            first = next(self._epoch(x, y, base[:, :2], g, w))
            self._set_guide(make_guide(self, *first, generator=g))
            if held is not None and self._guide is not empty_guide:
                raise ValueError(f"validation={self.validation} restores the heads' weights, which needs weights "
                                 f"without priors (validation=0 with a prior on a weight)")
            if self.optimizer == "lbfgs":
                if held is not None or self._guide is not empty_guide:
                    raise ValueError("optimizer='lbfgs' fits the weights to a stationary point of the likelihood: it "
                                     "needs validation=0 and weights without priors")
                xb, yb, wb = x[base], y[base], None if w is None else w[base]
                self.fit_report = train_lbfgs(lambda: self._nll(xb, yb, base.shape[1], wb),
                                              list(self.net.parameters()), max_iter=self.max_epochs,
                                              weight_decay=self.weight_decay)
            else:
                self.fit_report = train_elbo(
                    self, self._guide, lambda: self._epoch(x, y, base, g, w), n_total=base.shape[1], lr=self.lr,
                    weight_decay=self.weight_decay, max_epochs=self.max_epochs, patience=self.patience,
                    fast_loss=self._nll if self._guide is empty_guide else None,
                    validation=None if held is None else self._validation_loss(x, y, held, w),
                    keep=None if held is None else list(self.net.parameters()))
            self._weights = snapshot(self.net, self._guide)
        pinned = (a.std(axis=0) < CONSTANT_STD) if self.constant_actions == "exact" else np.zeros(a.shape[1], bool)
        self._out_std = np.where(pinned, 0.0, self.y_scaler.std)
        binary = two_valued(a) if self.binary_actions == "threshold" else None
        self._binary = binary if binary is not None and binary[0].size else None
        self._derive()
        return self

    # keeping a fitted model (bdi_ppl.models.saving: versioned, tensors only)
    save = save_model  # save(path) -> path
    load = classmethod(load_as)  # load(path) -> the fitted model saved there

    #: what a fit determines, besides the network's parameters (:func:`bdi_ppl.models.saving.save_model` keeps these)
    _FITTED = ("fit_report", "_weights", "_out_std", "_binary", "state_dim", "action_dim", "x_scaler", "y_scaler")
    _DERIVED = ("_act_cache",)  # computed from the fitted attributes by _derive

    def _derive(self) -> None:
        """The cheap ``act`` path's cache, from the fitted weights and scalers."""
        self._act_cache = (self.x_scaler.mean, self.x_scaler.std, self.y_scaler.mean, self._out_std,
                           single_input_weights(self._weights), ACTIVATIONS[self.net.activation][1])

    # ------------------------------------------------------------------ the Policy protocol
    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Episode start: a deterministic policy has nothing to draw."""

    def heads_predict(self, states: np.ndarray) -> np.ndarray:
        """Every head's action ``[H, N, D]`` (original units)."""
        self._check_fitted()
        s = as_float_array("states", states, 2, self.state_dim)
        out = numpy_mlp(self._weights, self.net.activation, self.x_scaler.transform(s))
        return out * self._out_std + self.y_scaler.mean

    def predict(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Head mean ``[N, D]`` (two-valued dimensions thresholded, as :meth:`act`) and per-dimension across-head
        variance ``[N, D]`` of the regressed values (original units)."""
        out = self.heads_predict(states)
        return self._snap(out[: self.act_heads].mean(axis=0)), out.var(axis=0)

    def _snap(self, mean: np.ndarray) -> np.ndarray:
        """``mean [..., D]`` with each two-valued dimension set to the nearer of its two values (a copy)."""
        if self._binary is None:
            return mean
        dims, lo, hi = self._binary
        mean = np.array(mean, dtype=np.float64)
        mean[..., dims] = np.where(mean[..., dims] > 0.5 * (lo + hi), hi, lo)
        return mean

    def uncertainty(self, states: np.ndarray) -> np.ndarray:
        """``σ²_θ(s)`` ``[N]``: across-head variance averaged over action dimensions (3.4)."""
        return self.predict(states)[1].mean(axis=1)

    def _heads_one(self, state: np.ndarray) -> np.ndarray:
        """Every head's standardised output ``[H, D]`` at one state ``[Q]`` (the cheap path)."""
        if self._weights is None:
            self._check_fitted()
        xm, xs, _, _, dense, phi = self._act_cache
        x = np.asarray(state, dtype=np.float64)
        if x.shape != xm.shape:
            raise ValueError(f"state must have shape {xm.shape}; got {x.shape}")
        return numpy_mlp_single(dense, phi, (x - xm) / xs)

    def uncertainty_one(self, state: np.ndarray) -> float:
        """:meth:`uncertainty` at one state ``[Q]`` as a float (per-step gating, no batching overhead)."""
        ys = self._act_cache[3]
        return float(np.mean(self._heads_one(state).var(axis=0) * ys**2))

    def act(self, state: np.ndarray) -> np.ndarray:
        """The head-mean action ``[D]`` at one state ``[Q]``: numpy on the heads' weights
        (:func:`~bdi_ppl.models.nets.numpy_mlp_single`), no torch, no autograd."""
        if self._weights is None:
            self._check_fitted()
        _, _, ym, ys, _, _ = self._act_cache
        return self._snap(self._heads_one(state)[: self.act_heads].mean(axis=0) * ys + ym)

    def to_inference_data(self, states: np.ndarray, actions: np.ndarray, num_samples: int = 100, chains: int = 4,
                          seed: int | None = None):
        """An ``arviz.InferenceData`` of the fitted heads at ``states`` with observed ``actions``; the heads
        are a ``head`` dim of the prediction, not chains (see
        :func:`bdi_ppl.models.arviz_export.ensemble_inference_data`); ``seed`` defaults to the model's."""
        from bdi_ppl.models.arviz_export import ensemble_inference_data

        return ensemble_inference_data(self, states, actions, num_samples=num_samples, chains=chains,
                                       seed=self.seed if seed is None else seed)


@register
class EnsemblePolicy(BatchedPolicy):
    """EnsembleDAgger / DP-OnIL policy: 5 bootstrap heads, 2 × 64 Hardswish (Table A.1, aperture task).

    Defaults: Adam lr 1e-3, weight decay 1e-5, minibatch 100, identity output; see
    :class:`BatchedPolicy` for the arguments.
    """

    def __init__(
        self,
        heads: int = 5,
        hidden: Sequence[int] = (64, 64),
        activation: str = "hardswish",
        lr: float = 1e-3,
        weight_decay: float = 1e-5,
        batch_size: int = 100,
        max_epochs: int = 300,
        patience: int = 30,
        bootstrap: bool = True,
        warm_start: bool = False,
        seed: int = 0,
        constant_actions: str = "exact",
        binary_actions: str = "threshold",
        input_std_floor: float = 0.0,
        validation: float = 0.0,
        action_noise: str = "constant",
        noise_floor: float = 0.25,
        act_heads: int | None = None,
        optimizer: str = "adam",
    ):
        super().__init__(heads, hidden, activation, lr, weight_decay, batch_size, max_epochs, patience,
                         bootstrap, warm_start, seed, constant_actions, binary_actions, input_std_floor, validation,
                         action_noise, noise_floor, act_heads, optimizer)
