"""Hyperparameter values of an :class:`~bdi_ppl.mhgp.MHGP`: the Pyro context its programs run in, and the point
(MAP) values of hyperparameters that carry a ``PyroSample`` prior, through an ``AutoDelta`` hyper-guide.

A hyperparameter is a ``PyroParam`` (a point estimate, type-II maximum likelihood) or, after the user sets e.g.
``m.beta = PyroSample(Gamma(2, 0.1))``, a latent site; :func:`hyper_values` makes every read inside its block see the
hyper-guide's MAP value, and the M-step's loss adds the log prior (:class:`~bdi_ppl.mhgp.collapsed.bound.ThesisELBO`).
Threads: every computation runs with ``num_threads`` torch intra-op threads (:func:`default_threads`).
"""

from __future__ import annotations

import functools
import weakref
from collections.abc import Callable
from contextlib import contextmanager

import pyro
import pyro.poutine as poutine
import torch
from pyro.infer.autoguide import AutoDelta
from pyro.infer.autoguide.initialization import init_to_mean
from pyro.nn.module import PyroModule, PyroParam
from torch.distributions import constraints

__all__ = ["DT", "local", "module_context", "hyper_guide", "hyper_values", "sample_sites", "set_param",
           "mark_parameters", "torch_threads", "default_threads", "threads"]

#: the dtype of all GP algebra
DT = torch.float64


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


def threads(model) -> int | None:
    """The model's ``num_threads``, else :func:`default_threads` of its data (``None`` before it has data)."""
    if model.num_threads is not None:
        return model.num_threads
    return None if model.state_ is None else default_threads(model.state_.S.shape[0])


@contextmanager
def module_context(model):
    """Pyro effects in the module's context, module-local parameters (no global param store), its threads."""
    with pyro.settings.context(module_local_params=True), model._pyro_context, torch_threads(threads(model)):
        yield


def local(fn: Callable) -> Callable:
    """Run ``fn(model, ...)`` inside :func:`module_context` of its first argument."""

    @functools.wraps(fn)
    def wrapped(model, *args, **kwargs):
        with module_context(model):
            return fn(model, *args, **kwargs)

    return wrapped


def sample_sites(model) -> list[tuple[PyroModule, str]]:
    """``(module, name)`` of every ``PyroSample`` hyperparameter of the model and its kernels."""
    return [(mod, name) for mod in model.modules() if isinstance(mod, PyroModule) for name in mod._pyro_samples]


@local
def hyper_model(model) -> None:
    """The prior over latent (``PyroSample``) hyperparameters only; what the hyper-guide fits."""
    for mod, name in sample_sites(model):
        getattr(mod, name)


def _init_to_mean_copy(site) -> torch.Tensor:
    """``init_to_mean`` returns ``prior.mean.detach()``, which for a Normal *is* the prior's ``loc``
    tensor: the AutoDelta parameter would share its storage and the in-place optimiser steps would
    drag the prior along (the log prior then never penalises anything). Copy it."""
    return init_to_mean(site).clone()


def hyper_guide(model) -> AutoDelta | None:
    """Point-estimate (MAP) guide for the model's ``PyroSample`` hyperparameters, or ``None`` (built once per set of
    sites and kept in the module's ``__dict__``, outside its ``state_dict``)."""
    names = tuple(sorted(f"{id(m)}.{n}" for m, n in sample_sites(model)))
    if not names:
        return None
    cached = model.__dict__.get("_hyper_guide_cache")
    if cached is None or cached[0] != names:
        with pyro.settings.context(module_local_params=True):
            guide = AutoDelta(functools.partial(hyper_model, model), init_loc_fn=_init_to_mean_copy)
            guide()  # build its parameters now
        model.__dict__["_hyper_guide_cache"] = (names, guide)
    return model.__dict__["_hyper_guide_cache"][1]


@contextmanager
def hyper_values(model):
    """Hyperparameters read inside this block are the fitted ones (MAP values for priors)."""
    guide = hyper_guide(model)
    with module_context(model):
        if guide is None:
            yield
        else:
            with poutine.replay(trace=poutine.trace(guide).get_trace()):
                yield


def set_param(model, name: str, value: torch.Tensor, constraint=constraints.real) -> None:
    """Set ``model.<name>`` to a ``PyroParam`` at ``value``, unless the user gave it a prior (``PyroSample``)."""
    if name in model._pyro_samples:  # a user prior: leave it alone
        return
    setattr(model, name, PyroParam(value, constraint))


def mark_parameters(model) -> None:
    """``pyro.infer.SVI`` reads ``site["value"].unconstrained()``; in module-local mode Pyro sets it
    for ``PyroParam`` values but not for plain ``nn.Parameter`` s (the GPyTorch raw kernel
    parameters), which are their own unconstrained value."""
    for p in model.parameters():
        if not hasattr(p, "unconstrained"):
            p.unconstrained = weakref.ref(p)
