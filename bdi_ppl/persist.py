"""The file format of a saved fitted model: a versioned header and tensors, read without unpickling code.

A file is one ``torch.save`` of a dict ``{"format": ..., "format_version": ..., "bdi_ppl_version": ...,
"kind": ..., "payload": ...}`` and is read back with ``torch.load(weights_only=True)``, whose unpickler builds
only tensors and plain containers (dict, list, tuple, str, int, float, bool, None): a file cannot run code when it
is loaded, whoever wrote it. The payload is made by :func:`encode`, which turns numpy arrays and the package's own
record dataclasses (a whitelist, :data:`RECORDS`) into tagged dicts of tensors and refuses anything else; numpy arrays
travel as tensors of the same dtype and bytes, so a loaded model computes bit-identically.

A file from another ``format_version`` (or a file of another kind, or not a bdi_ppl model file) is refused with a
``ValueError`` that says what the file is and what was expected.

>>> import os, tempfile
>>> p = os.path.join(tempfile.mkdtemp(), "x.pt")
>>> _ = write_model_file(p, "example", {"w": np.arange(3.0), "name": "a"})
>>> read_model_file(p, "example")["w"]
array([0., 1., 2.])
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["FORMAT", "FORMAT_VERSION", "RECORDS", "constructor_settings", "encode", "decode", "write_model_file",
           "read_model_file"]

FORMAT = "bdi_ppl-model"
#: bumped whenever a saved payload's meaning changes; a file of another version is refused
FORMAT_VERSION = 1

#: dataclasses that may appear in a payload, by tag -> "module:qualname" (nothing else is rebuilt from a file)
RECORDS = {
    "Scaler": "bdi_ppl.models.scaling:Scaler",
    "FitReport": "bdi_ppl.models.training:FitReport",
    "SparseState": "bdi_ppl.mhgp.svi.bound:SparseState",
    "SparseGP": "bdi_ppl.mhgp.svi.family:SparseGP",
}
_TAG_OF = {path: tag for tag, path in RECORDS.items()}


def constructor_settings(obj: Any, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """The keywords that rebuild ``obj``: every argument of its class's ``__init__`` but ``skip``, read from the
    attribute of the same name (the saved models keep each constructor argument under its own name)."""
    names = [p for p in inspect.signature(type(obj).__init__).parameters if p != "self" and p not in skip]
    missing = [n for n in names if not hasattr(obj, n)]
    if missing:  # pragma: no cover - a class that renames an argument must say how to save it
        raise TypeError(f"{type(obj).__name__} keeps no attribute for constructor argument(s) {missing}")
    return {n: getattr(obj, n) for n in names}


def _record_class(tag: str) -> type:
    module, name = RECORDS[tag].split(":")
    return getattr(importlib.import_module(module), name)


def encode(obj: Any, where: str = "payload") -> Any:
    """``obj`` as tensors and plain containers: numpy arrays and numpy scalars become tagged tensors / Python numbers,
    :data:`RECORDS` dataclasses tagged dicts of their fields; anything else raises ``TypeError`` naming where it is."""
    if isinstance(obj, np.generic):  # before float: np.float64 is a float, but pickles as a numpy global
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, torch.Tensor):
        return obj.detach().clone()
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            raise TypeError(f"{where}: an object array cannot be saved")
        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, tuple):
        return tuple(encode(v, f"{where}[{i}]") for i, v in enumerate(obj))
    if isinstance(obj, list):
        return [encode(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, dict):
        for k in obj:
            if not isinstance(k, (str, int, float)) or isinstance(k, str) and k.startswith("__"):
                raise TypeError(f"{where}: dict key {k!r} cannot be saved (str, int or float keys only)")
        return {k: encode(v, f"{where}[{k!r}]") for k, v in obj.items()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        tag = _TAG_OF.get(f"{type(obj).__module__}:{type(obj).__qualname__}")
        if tag is None:
            raise TypeError(f"{where}: a {type(obj).__qualname__} cannot be saved (not one of {sorted(RECORDS)})")
        fields = {f.name: encode(getattr(obj, f.name), f"{where}.{f.name}") for f in dataclasses.fields(obj)}
        return {"__record__": tag, "fields": fields}
    raise TypeError(f"{where}: a {type(obj).__qualname__} cannot be saved (tensors, arrays, numbers, strings, "
                    "lists, tuples, dicts and the package's records only)")


def decode(obj: Any) -> Any:
    """The inverse of :func:`encode`."""
    if isinstance(obj, tuple):
        return tuple(decode(v) for v in obj)
    if isinstance(obj, list):
        return [decode(v) for v in obj]
    if isinstance(obj, dict):
        if "__ndarray__" in obj:
            return obj["__ndarray__"].numpy()
        if "__record__" in obj:
            tag = obj["__record__"]
            if tag not in RECORDS:
                raise ValueError(f"the file holds a record {tag!r} this version does not know")
            return _record_class(tag)(**{k: decode(v) for k, v in obj["fields"].items()})
        return {k: decode(v) for k, v in obj.items()}
    return obj


def _version() -> str:
    from bdi_ppl import __version__

    return __version__


def write_model_file(path: str | Path, kind: str, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (:func:`encode` d) as a model file of ``kind`` at ``path`` (parent folders made)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format": FORMAT, "format_version": FORMAT_VERSION, "bdi_ppl_version": _version(), "kind": kind,
            "payload": encode(payload)}
    torch.save(data, path)
    return path


def read_model_file(path: str | Path, kind: str | tuple[str, ...]) -> dict[str, Any]:
    """The decoded payload of the model file at ``path``; ``kind``: the kind(s) the caller can load.

    :raises ValueError: not a bdi_ppl model file, another ``format_version``, or another kind.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # a pickle that needs code (or no pickle at all) is refused here
        raise ValueError(f"path {path} is not a bdi_ppl model file (it cannot be read as tensors and plain "
                         f"containers: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''})") from err
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"path {path} is not a bdi_ppl model file (no {FORMAT!r} header)")
    version = data.get("format_version")
    if version != FORMAT_VERSION:
        raise ValueError(f"path {path} has format_version {version!r} (written by bdi_ppl "
                         f"{data.get('bdi_ppl_version')}); this bdi_ppl ({_version()}) reads format_version "
                         f"{FORMAT_VERSION}: load it with the version that wrote it and refit, or refit")
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    if data.get("kind") not in kinds:
        raise ValueError(f"path {path} holds a {data.get('kind')!r}, expected {' or '.join(map(repr, kinds))}")
    return decode(data["payload"])
