"""Save and load a fitted chapter-3 model: :class:`~bdi_ppl.models.ensemble.EnsemblePolicy`,
:class:`~bdi_ppl.models.mlp.MLPPolicy` (both :class:`~bdi_ppl.models.ensemble.BatchedPolicy`) and
:class:`~bdi_ppl.models.precision.PrecisionEstimator`, in the package's model file format (:mod:`bdi_ppl.persist`:
a versioned header and tensors, read with ``torch.load(weights_only=True)``, never unpickling code).

What a file holds: the class (one of :data:`MODEL_CLASSES`), its constructor keywords (every argument of its
``__init__``, read from the attribute of the same name), the network's ``state_dict`` and shape, and the attributes a
fit determines (each class's ``_FITTED``: the point-estimate weights that ``act`` / ``predict`` use, the scalers, the
pinned and two-valued action dimensions, the fit report). What it does not hold: the Pyro guide and any ``PyroSample``
prior put on a weight (code, not data). A loaded model predicts exactly as the saved one; to refit it with a prior on
its weights, attach the prior again.

>>> import os, tempfile, numpy as np
>>> from bdi_ppl.models import EnsemblePolicy
>>> S = np.linspace(0, 1, 40)[:, None]
>>> pol = EnsemblePolicy(heads=2, max_epochs=2).fit(S, np.sin(S))
>>> p = save_model(pol, os.path.join(tempfile.mkdtemp(), "policy.pt"))
>>> bool(np.array_equal(load_model(p).predict(S)[0], pol.predict(S)[0]))
True
"""

from __future__ import annotations

from pathlib import Path

import torch

from bdi_ppl.models.nets import BatchedMLP, NeuralModel, local_params
from bdi_ppl.persist import constructor_settings, read_model_file, write_model_file

__all__ = ["MODEL_CLASSES", "KIND", "register", "save_model", "load_model", "load_as"]

KIND = "chapter3-model"

#: the classes a file may name, by name (nothing else is constructed from a file); filled by :func:`register`
MODEL_CLASSES: dict[str, type] = {}


def register(cls: type) -> type:
    """Class decorator: ``cls`` may be saved and loaded (its module imports this one, never the reverse)."""
    MODEL_CLASSES[cls.__name__] = cls
    return cls


def save_model(model: NeuralModel, path: str | Path) -> Path:
    """Write the fitted ``model`` to ``path`` (conventionally ``*.pt``); returns the path.

    :raises TypeError: ``model`` is not one of :data:`MODEL_CLASSES`.
    :raises RuntimeError: ``model`` is not fitted.
    """
    name = type(model).__name__
    if MODEL_CLASSES.get(name) is not type(model):
        raise TypeError(f"model must be one of {', '.join(MODEL_CLASSES)}; got {type(model).__name__}")
    if getattr(model, "_weights", None) is None:
        raise RuntimeError(f"model ({name}) is not fitted: call fit first, then save")
    net = model.net
    payload = {
        "class": name,
        "settings": constructor_settings(model),
        "net": {"heads": net.heads, "in_dim": net.in_dim, "out_dim": net.out_dim, "hidden": net.hidden,
                "activation": net.activation, "state_dict": dict(net.state_dict())},
        "fitted": {k: getattr(model, k) for k in model._FITTED},
    }
    return write_model_file(path, KIND, payload)


def load_model(path: str | Path) -> NeuralModel:
    """The model saved at ``path`` by :func:`save_model`, fitted, predicting exactly as the saved one.

    :raises ValueError: not a model file, a file of another format version, or of another kind of model.
    """
    data = read_model_file(path, KIND)
    name = data["class"]
    if name not in MODEL_CLASSES:
        raise ValueError(f"path {path} holds a {name!r}, which is not one of {', '.join(MODEL_CLASSES)}")
    model = MODEL_CLASSES[name](**data["settings"])
    spec = data["net"]
    with local_params():
        if not hasattr(model, "net"):
            model.net = BatchedMLP(spec["heads"], spec["in_dim"], spec["out_dim"], spec["hidden"],
                                   spec["activation"])
        with torch.no_grad():
            model.net.load_state_dict(spec["state_dict"], strict=False)  # weights under a prior are not parameters
    for k, v in data["fitted"].items():
        setattr(model, k, v)
    model._derive()
    return model


def load_as(cls: type, path: str | Path) -> NeuralModel:
    """:func:`load_model`, refusing a file that holds no ``cls`` (the models' ``load`` classmethod)."""
    model = load_model(path)
    if not isinstance(model, cls):
        raise ValueError(f"path {path} holds a {type(model).__name__}, not a {cls.__name__}")
    return model
