"""Save and load a fitted :class:`~bdi_ppl.mhgp.MHGP` in the package's model file format (:mod:`bdi_ppl.persist`: a
versioned header and tensors, read with ``torch.load(weights_only=True)``, never unpickling code).

What a file holds:

* the constructor keywords (``num_components``, ``heteroscedastic``, ``seed`` and every fitting / selection setting);
* every parameter of the module (``state_dict``: ``β``, ``μ0``, ``Λ``, the homoscedastic noise and each kernel's raw
  hyperparameters), and the MAP values of ``PyroSample`` hyperparameters (the hyper-guide's parameters);
* the fitted state ``state_`` (:class:`~bdi_ppl.mhgp.state.MHGPState`: data, q(Z), q(v), pivots, the SVI engine's
  sparse factors, the fit record);
* for each kernel, its structure (module classes, constraint transforms, parameter shapes) and, when it is one the
  package builds (the default ``ScaleKernel(RBFKernel)`` or C.2.1's :func:`~bdi_ppl.mhgp.kernels.unit_rbf`), its name.

What it does not hold is code: a custom GPyTorch kernel's class, a ``PyroSample`` prior's distribution, an engine
object. So a model with the package's kernels and no priors loads by itself (``MHGP.load(path)``); a model with a
custom kernel or a prior loads into a model built the same way (``MHGP.load(path, model=MHGP(kernel=..., ...))`` with
the same priors attached), and the file's structure is checked against it. The engine is not kept: a loaded model
predicts (bit-identically to the saved one) and can be a start for a new fit (``fit(..., init_from=loaded)``); pass
``engine=`` to the model given as ``model`` to refit with SVI.

>>> import os, tempfile, numpy as np
>>> from bdi_ppl.mhgp import MHGP
>>> S = np.linspace(0, 6, 30)[:, None]
>>> m = MHGP(num_components=2, max_iter=3).fit(S, np.sin(S))
>>> p = m.save(os.path.join(tempfile.mkdtemp(), "mhgp.pt"))
>>> bool(np.array_equal(MHGP.load(p).predict(S).action, m.predict(S).action))
True
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch
from pyro.nn.module import to_pyro_module_

from bdi_ppl.mhgp.hyper import hyper_guide, sample_sites
from bdi_ppl.mhgp.kernels import default_kernel, unit_rbf
from bdi_ppl.mhgp.state import MHGPState
from bdi_ppl.persist import constructor_settings, read_model_file, write_model_file

__all__ = ["KIND", "save_mhgp", "load_mhgp"]

KIND = "mhgp"
_RECIPES = {"default": default_kernel, "unit_rbf": unit_rbf}
_NOT_SETTINGS = ("kernel", "noise_kernel", "engine", "beta")  # stored otherwise (beta: a parameter)


def kernel_structure(kernel: torch.nn.Module) -> list:
    """``[(module path, class name, constraint transform or None), ...]`` and ``[(parameter, shape), ...]`` of a
    kernel: what a kernel built by code must match to take a file's parameters."""
    mods = [(n, type(m).__name__, getattr(getattr(m, "_transform", None), "__name__", None))
            for n, m in kernel.named_modules()]
    shapes = [(k, list(v.shape)) for k, v in kernel.state_dict().items()]
    return [mods, shapes]


def _reference(recipe: str) -> list:
    k = _RECIPES[recipe]().double()
    to_pyro_module_(k)
    return kernel_structure(k)


def kernel_recipe(kernel: torch.nn.Module) -> str | None:
    """The name of the package's kernel that ``kernel`` is (``"default"``, ``"unit_rbf"``), or ``None`` (custom)."""
    own = kernel_structure(kernel)
    return next((name for name in _RECIPES if _reference(name) == own), None)


def save_mhgp(model, path: str | Path) -> Path:
    """Write the fitted ``model`` to ``path`` (conventionally ``*.pt``); returns the path (see the module docstring).

    :raises RuntimeError: the model has no fitted state.
    """
    model._check_fitted()
    guide = hyper_guide(model)
    payload = {
        "settings": constructor_settings(model, _NOT_SETTINGS),
        "kernels": {"f": [kernel_structure(k) for k in model.kernel_f], "g": kernel_structure(model.kernel_g),
                    "f_recipe": [kernel_recipe(k) for k in model.kernel_f], "g_recipe": kernel_recipe(model.kernel_g),
                    "default_f": model._default_f, "default_g": model._default_g},
        "priors": sorted(_site_names(model)),
        "state_dict": dict(model.state_dict()),
        "hyper_guide": None if guide is None else dict(guide.state_dict()),
        "state": {f.name: getattr(model.state_, f.name) for f in dataclasses.fields(MHGPState)},
        "engine": None if model.engine is None else type(model.engine).__name__,
    }
    return write_model_file(path, KIND, payload)


def _site_names(model) -> list[str]:
    names = {id(m): n for n, m in model.named_modules()}
    return [f"{names[id(mod)]}.{name}".lstrip(".") for mod, name in sample_sites(model)]


def _build(cls: type, data: dict, path: Path):
    ks = data["kernels"]
    if data["priors"]:
        raise ValueError(f"path {path} holds an MHGP with priors on {', '.join(data['priors'])}: a prior is code, "
                         "not stored; build the model with the same kernels and priors and pass it as model=")
    if None in ks["f_recipe"] or ks["g_recipe"] is None:
        raise ValueError(f"path {path} holds an MHGP with a custom kernel (not stored: a kernel is code); build "
                         "the model with the same kernels and pass it as model=")
    s = data["settings"]
    kf = None if ks["default_f"] else [_RECIPES[r]() for r in ks["f_recipe"]]
    kg = None if ks["default_g"] else _RECIPES[ks["g_recipe"]]()
    return cls(kernel=kf, noise_kernel=kg, **s)


def _check_like(cls: type, model, data: dict, path: Path) -> None:
    if not isinstance(model, cls):
        raise TypeError(f"model must be an {cls.__name__} built like the saved one; got {type(model).__name__}")
    ks = data["kernels"]
    if model.num_components != data["settings"]["num_components"]:
        raise ValueError(f"model has num_components={model.num_components}, the file at {path} "
                         f"{data['settings']['num_components']}")
    priors = sorted(_site_names(model))
    if priors != data["priors"]:
        raise ValueError(f"model has priors on {priors or 'nothing'}, the saved one on {data['priors'] or 'nothing'} "
                         f"(file {path}): attach the same priors")
    own = [kernel_structure(k) for k in model.kernel_f]
    for m, (mine, theirs) in enumerate(zip(own, ks["f"], strict=True)):
        if mine != theirs:
            raise ValueError(f"model's kernel_f[{m}] is not built like the saved one (file {path}): "
                             f"saved {theirs}, given {mine}")
    if kernel_structure(model.kernel_g) != ks["g"]:
        raise ValueError(f"model's kernel_g is not built like the saved one (file {path}): saved {ks['g'][0]}")


def _resize_params(model, state_dict: dict) -> None:
    """Give each parameter the saved shape (``Λ`` is ``[N, D]`` after a fit, ``[1, 1]`` when constructed)."""
    for key, value in state_dict.items():
        owner, _, name = key.rpartition(".")
        mod = model.get_submodule(owner) if owner else model
        p = mod._parameters.get(name)
        if p is not None and p.shape != value.shape:
            mod._parameters[name] = torch.nn.Parameter(torch.empty_like(value, dtype=p.dtype))


def load_mhgp(cls: type, path: str | Path, model=None):
    """The MHGP saved at ``path`` by :func:`save_mhgp` (``MHGP.load(path, model)``).

    :param cls: the model class (:class:`~bdi_ppl.mhgp.MHGP`; this module never imports it).
    :param model: ``None`` (a model with the package's kernels and no priors is rebuilt from the file), or an
        unfitted MHGP built like the saved one (the same kernels, the same ``PyroSample`` priors), which receives the
        file's settings, parameters and fitted state.
    :raises ValueError: not a model file, another format version, not an MHGP, or ``model`` not built like it.
    """
    path = Path(path)
    data = read_model_file(path, KIND)
    if model is None:
        model = _build(cls, data, path)
    else:
        _check_like(cls, model, data, path)
        for k, v in data["settings"].items():
            setattr(model, k, v)
    _resize_params(model, data["state_dict"])
    with torch.no_grad():
        model.load_state_dict(data["state_dict"])
    model.state_ = MHGPState(**data["state"])
    model._predictor = None
    if data["hyper_guide"] is not None:
        with torch.no_grad():
            hyper_guide(model).load_state_dict(data["hyper_guide"])
    return model
