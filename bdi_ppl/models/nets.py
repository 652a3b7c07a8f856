"""Shared neural building blocks: a batched multi-head MLP as a :class:`~pyro.nn.PyroModule` and the plumbing every
neural model of the package shares. The SVI training loop (:func:`train_elbo`) lives in
:mod:`bdi_ppl.models.training`, the input / output scalers and the array checks in :mod:`bdi_ppl.models.scaling`;
both are re-exported here.

**Batched heads.** :class:`BatchedMLP` holds ``H`` independent MLPs as stacked weights
``W_l ∈ R^{H × in × out}`` and evaluates all of them in one batched computation

.. math::  h_{l+1} = \\phi(h_l W_l + b_l), \\qquad h_l ∈ R^{H × N × d_l},

(``torch.baddbmm``), never a Python loop over heads. Weights are ordinary ``nn.Parameter`` s, so a user
can replace any of them by a prior after construction, e.g.
``model.net.layers[0].weight = PyroSample(dist.Normal(0., 1.).expand([H, i, o]).to_event(3))``.

**Parameter store.** Nothing here touches Pyro's global parameter store: modules are created and
called inside :func:`local_params` (``pyro.settings.context(module_local_params=True)``; the modules'
``__call__`` enters it themselves), and are trained by a plain ``torch.optim.Adam`` over the module's
(and its guide's) own ``.parameters()`` with ``Trace_ELBO().differentiable_loss(model, guide, ...)`` —
the pattern Pyro recommends in :class:`pyro.infer.elbo.ELBO`. Where the guide is empty (no latent
sites) or the estimator is known (the CVAE's mean-field ELBO), :func:`train_elbo` runs a plain-torch
copy of the same loss (3-10× faster; tests check it equals Pyro's). Two instances never share weights.

**Randomness and threads.** Weight initialisation, minibatch order and bootstrap draws come from an
explicit ``torch.Generator``; :class:`~pyro.infer.autoguide.AutoDelta` initialisation (only when a
user put priors on weights) runs under ``torch.random.fork_rng``, so the global RNG is neither used
nor changed. Fits run with one torch thread (:func:`single_thread`, restored after).

**Prediction.** After a fit the point-estimate weights are copied to float64 numpy
(:func:`snapshot`); ``predict`` / ``act`` run :func:`numpy_mlp` / :func:`numpy_mlp_single` on them
(no torch, no autograd: tens of µs per ``act``).

>>> import torch
>>> g = torch.Generator().manual_seed(0)
>>> net = BatchedMLP(heads=3, in_dim=2, out_dim=1, hidden=(8, 8), activation="tanh", generator=g)
>>> tuple(net(torch.zeros(5, 2)).shape)
(3, 5, 1)
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator, Sequence

import numpy as np
import pyro
import torch
from pyro import poutine
from pyro.infer.autoguide import AutoDelta, init_to_sample
from pyro.nn import PyroModule, pyro_method
from pyro.poutine.util import site_is_subsample

from bdi_ppl.models.scaling import CONSTANT_STD, Scaler, as_float_array, std_floor
from bdi_ppl.models.training import FitReport, single_thread, train_elbo

__all__ = [
    "ACTIVATIONS",
    "activation_name",
    "CONSTANT_STD",
    "BatchedLinear",
    "BatchedMLP",
    "Scaler",
    "FitReport",
    "local_params",
    "as_float_array",
    "has_latent_sites",
    "make_guide",
    "train_elbo",
    "numpy_mlp",
    "snapshot",
    "NeuralModel",
    "empty_guide",
    "single_thread",
    "single_input_weights",
    "numpy_mlp_single",
    "std_floor",
]

#: activation name -> (torch module class, numpy implementation)
def _np_hardswish(x: np.ndarray) -> np.ndarray:
    t = x + 3.0
    np.clip(t, 0.0, 6.0, out=t)
    t *= x
    t *= 1.0 / 6.0
    return t


#: activation name -> (torch module class, numpy implementation; may overwrite its (temporary) input)
ACTIVATIONS: dict[str, tuple[type[torch.nn.Module], Callable[[np.ndarray], np.ndarray]]] = {
    "hardswish": (torch.nn.Hardswish, _np_hardswish),
    "tanh": (torch.nn.Tanh, lambda x: np.tanh(x, out=x)),
    "relu": (torch.nn.ReLU, lambda x: np.maximum(x, 0.0, out=x)),
}


_FUNCTIONAL: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "hardswish": torch.nn.functional.hardswish,
    "tanh": torch.tanh,
    "relu": torch.relu,
}


def activation_name(activation: str) -> str:
    """``activation`` checked (one of :data:`ACTIVATIONS`, any case) and lower-cased."""
    if not isinstance(activation, str):
        raise TypeError(f"activation must be a string; got {type(activation).__name__}")
    name = activation.lower()
    if name not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}; got {activation!r}")
    return name


def local_params() -> contextlib.AbstractContextManager:
    """Context in which PyroModules keep their parameters locally (no global param store)."""
    return pyro.settings.context(module_local_params=True)


class BatchedLinear(PyroModule):
    """``H`` affine maps ``y_h = x_h W_h + b_h`` with ``W: [H, in, out]``, ``b: [H, 1, out]``.

    Initialised like ``torch.nn.Linear`` (``U(−1/√in, 1/√in)``) from the given generator.
    """

    def __init__(self, heads: int, in_dim: int, out_dim: int, generator: torch.Generator | None = None):
        with local_params():
            super().__init__()
        self.in_dim = int(in_dim)
        bound = 1.0 / math.sqrt(in_dim)
        u = lambda *shape: (torch.rand(*shape, generator=generator) * 2 - 1) * bound  # noqa: E731
        self.weight = torch.nn.Parameter(u(heads, in_dim, out_dim))
        self.bias = torch.nn.Parameter(u(heads, 1, out_dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class BatchedMLP(PyroModule):
    """``H`` MLPs ``in → hidden… → out`` evaluated as one batched computation.

    :param heads: number of heads ``H``.
    :param in_dim: input dimension.
    :param out_dim: output dimension (identity output activation).
    :param hidden: hidden layer sizes, e.g. ``(64, 64)``.
    :param activation: ``"hardswish"``, ``"tanh"`` or ``"relu"``.
    :param generator: ``torch.Generator`` for the initial weights.

    ``forward(x)`` takes ``[N, in]`` (shared by all heads) or ``[H, N, in]`` and returns ``[H, N, out]``.
    """

    def __init__(
        self,
        heads: int,
        in_dim: int,
        out_dim: int,
        hidden: Sequence[int] = (64, 64),
        activation: str = "hardswish",
        generator: torch.Generator | None = None,
    ):
        with local_params():
            super().__init__()
        for name, v in (("heads", heads), ("in_dim", in_dim), ("out_dim", out_dim)):
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive int; got {v!r}")
        hidden = tuple(int(h) for h in hidden)
        if any(h < 1 for h in hidden):
            raise ValueError(f"hidden sizes must be positive; got {hidden}")
        self.heads, self.in_dim, self.out_dim, self.hidden = int(heads), int(in_dim), int(out_dim), hidden
        self.activation = activation_name(activation)
        dims = (self.in_dim, *hidden, self.out_dim)
        self.layers = PyroModule[torch.nn.ModuleList](
            [BatchedLinear(self.heads, i, o, generator) for i, o in zip(dims[:-1], dims[1:], strict=True)]
        )
        self.act = ACTIVATIONS[self.activation][0]()

    def __call__(self, *args: object, **kwargs: object) -> torch.Tensor:
        with local_params():  # never touch the global param store, whoever calls
            return super().__call__(*args, **kwargs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.heads, *x.shape)
        n = len(self.layers)
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < n - 1:
                x = self.act(x)
        return x

    def raw_forward(self, x: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` on the raw ``nn.Parameter`` s, bypassing PyroModule attribute handling
        (≈3× faster; only valid while no weight has a prior — used by the maximum-likelihood fast path)."""
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.heads, *x.shape)
        n = len(self.layers)
        act = _FUNCTIONAL[self.activation]
        for i, layer in enumerate(self.layers._modules.values()):
            p = layer._parameters
            x = torch.baddbmm(p["bias"], x, p["weight"])
            if i < n - 1:
                x = act(x)
        return x

    @pyro_method
    def weights(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """The current ``(W, b)`` of every layer, read inside the Pyro context (so a conditioned /
        replayed value of a weight with a prior is returned)."""
        return [(layer.weight, layer.bias) for layer in self.layers]


def numpy_mlp(weights: Sequence[tuple[np.ndarray, np.ndarray]], activation: str, x: np.ndarray) -> np.ndarray:
    """The same computation as :meth:`BatchedMLP.forward` in numpy (the low-overhead ``act`` path).

    :param weights: ``[(W [H, in, out], b [H, 1, out]), ...]``.
    :param x: ``[N, in]`` or ``[H, N, in]``.
    :returns: ``[H, N, out]``.
    """
    phi = ACTIVATIONS[activation][1]
    n = len(weights)
    for i, (w, b) in enumerate(weights):
        x = np.matmul(x, w) + b
        if i < n - 1:
            x = phi(x)
    return x


def single_input_weights(
    weights: Sequence[tuple[np.ndarray, np.ndarray]],
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Rewrite ``H`` batched heads for one shared input vector (the cheap ``act`` path): the first
    layer concatenated over heads (``W [in, H·out]``, ``b [H·out]``), later layers unchanged
    (``[H, in, out]``). Evaluate with :func:`numpy_mlp_single`."""
    (w0, b0), rest = weights[0], list(weights[1:])
    h, n_in, n_out = w0.shape
    first = (np.ascontiguousarray(np.concatenate(list(w0), axis=1)), b0.reshape(h * n_out).copy())
    return [first, *[(np.ascontiguousarray(w), b.copy()) for w, b in rest]]


def numpy_mlp_single(dense: Sequence[tuple[np.ndarray, np.ndarray]], phi: Callable, x: np.ndarray) -> np.ndarray:
    """``[H, out]`` outputs of all heads at one standardised input ``x [in]`` (see
    :func:`single_input_weights`); the same arithmetic as :func:`numpy_mlp` up to float rounding."""
    (w0, b0), rest = dense[0], dense[1:]
    h = rest[0][0].shape[0] if rest else 1
    z = x @ w0 + b0
    if not rest:
        return z.reshape(h, -1)
    z = phi(z).reshape(h, 1, -1)
    for i, (w, b) in enumerate(rest):
        z = np.matmul(z, w)
        z += b
        if i < len(rest) - 1:
            z = phi(z)
    return z[:, 0, :]


def has_latent_sites(model: Callable, *args: object) -> bool:
    """True if ``model(*args)`` has unobserved sample sites (e.g. a ``PyroSample`` prior on a weight)."""
    with torch.no_grad():
        tr = poutine.trace(model).get_trace(*args)
    return any(
        s["type"] == "sample" and not s["is_observed"] and not site_is_subsample(s)
        and not s["infer"].get("_deterministic", False)
        for s in tr.nodes.values()
    )


def _empty_guide(*args: object, **kwargs: object) -> None:
    """The guide of a model without latent sites (SVI on it is maximum likelihood)."""
    return None


def make_guide(model: PyroModule, *args: object, generator: torch.Generator | None = None) -> Callable:
    """A point-estimate guide: :class:`AutoDelta` if ``model`` has latent sites, else an empty guide
    (the ELBO is then the log-likelihood and SVI is maximum likelihood). AutoDelta starts from a prior
    sample drawn under ``fork_rng`` with a seed from ``generator``."""
    if not has_latent_sites(model, *args):
        return _empty_guide
    seed = int(torch.randint(0, 2**62, (1,), generator=generator)) if generator is not None else 0
    guide = AutoDelta(model, init_loc_fn=init_to_sample)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        guide(*args)  # materialise the guide's parameters
    return guide


empty_guide = _empty_guide


def snapshot(net: BatchedMLP, guide: Callable) -> list[tuple[np.ndarray, np.ndarray]]:
    """Point-estimate weights of ``net`` as float64 numpy arrays (conditioned on an AutoDelta guide's
    values when the weights have priors)."""
    with torch.no_grad(), local_params():
        if isinstance(guide, AutoDelta):
            with poutine.condition(data=guide.median()):
                ws = net.weights()
        else:
            ws = net.weights()
        return [(w.detach().double().numpy().copy(), b.detach().double().numpy().copy()) for w, b in ws]



class NeuralModel(PyroModule):
    """Shared plumbing of the package's neural models: seeding, lazy construction of the
    :class:`BatchedMLP` once the data dimensions are known, re-initialisation at every fit (a fit is a
    pure function of data and seed unless ``warm_start``), minibatch index streams, and the numpy
    point-estimate weights used by ``act`` / ``predict``.

    :param seed: seed of the model's ``torch.Generator`` (init, minibatch order, bootstrap, latents).
    """

    def __init__(self, seed: int = 0):
        with local_params():  # the module's Pyro context must be created in local-param mode
            super().__init__()
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
            raise TypeError(f"seed must be an int; got {type(seed).__name__}")
        self.seed = int(seed)
        self.fit_report: FitReport | None = None
        self._weights: list[tuple[np.ndarray, np.ndarray]] | None = None
        self._set_guide(_empty_guide)

    def _set_guide(self, guide: Callable) -> None:
        """Keep the guide out of the module tree (an AutoDelta is itself a PyroModule: registering it
        as a submodule would make Pyro treat it as part of the model)."""
        self.__dict__["_guide"] = guide

    def __call__(self, *args: object, **kwargs: object) -> object:
        with local_params():  # never touch the global param store, whoever calls
            return super().__call__(*args, **kwargs)

    def _generator(self, offset: int = 0) -> torch.Generator:
        return torch.Generator().manual_seed(self.seed * 1_000_003 + offset)

    @staticmethod
    def _reinit(module: torch.nn.Module, generator: torch.Generator) -> None:
        """Redraw every (non-prior) weight of every :class:`BatchedLinear` like ``nn.Linear``."""
        with torch.no_grad():
            for m in module.modules():
                if isinstance(m, BatchedLinear):
                    for name in ("weight", "bias"):
                        p = m._parameters.get(name)
                        if p is not None:
                            bound = 1.0 / math.sqrt(m.in_dim)
                            p.copy_((torch.rand(p.shape, generator=generator) * 2 - 1) * bound)

    @staticmethod
    def _batches(n: int, batch_size: int, generator: torch.Generator) -> Iterator[torch.Tensor]:
        perm = torch.randperm(n, generator=generator)
        for k in range(0, n, batch_size):
            yield perm[k : k + batch_size]

    def _check_fitted(self) -> None:
        if self._weights is None:
            raise RuntimeError(f"{type(self).__name__} is not fitted: call fit(...) first")
