"""The model file format (bdi_ppl.persist): versioned, tensors and plain containers only, nothing unpickled."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from bdi_ppl import persist
from bdi_ppl.models.scaling import Scaler


def test_round_trip_is_exact(tmp_path):
    x = np.random.default_rng(0).normal(size=(4, 3))
    payload = {"x": x, "i": np.arange(3, dtype=np.int32), "t": (x[0], [1, 2.5, None, "s"]), "k": {0.1: 2.0},
               "sc": Scaler(mean=x[0], std=x[1]), "n": np.float64(1.5)}
    back = persist.read_model_file(persist.write_model_file(tmp_path / "a.pt", "k", payload), "k")
    np.testing.assert_array_equal(back["x"], x)
    assert back["x"].dtype == x.dtype and back["i"].dtype == np.int32 and back["n"] == 1.5
    assert isinstance(back["t"], tuple) and back["t"][1] == [1, 2.5, None, "s"] and back["k"] == {0.1: 2.0}
    assert isinstance(back["sc"], Scaler) and np.array_equal(back["sc"].std, x[1])


def test_another_format_version_is_refused(tmp_path, monkeypatch):
    path = persist.write_model_file(tmp_path / "old.pt", "k", {"a": 1})
    monkeypatch.setattr(persist, "FORMAT_VERSION", persist.FORMAT_VERSION + 1)
    with pytest.raises(ValueError, match=r"format_version 1 .* reads format_version 2"):
        persist.read_model_file(path, "k")


class _Evil:
    def __reduce__(self):
        return (print, ("this must never run",))


def test_files_that_would_run_code_are_refused(tmp_path, capsys):
    bad = tmp_path / "evil.pt"
    torch.save({"format": persist.FORMAT, "payload": _Evil()}, bad)
    with pytest.raises(ValueError, match="is not a bdi_ppl model file"):
        persist.read_model_file(bad, "k")
    plain = tmp_path / "plain.pkl"
    plain.write_bytes(pickle.dumps(_Evil(), protocol=2))
    with pytest.raises(ValueError, match="is not a bdi_ppl model file"):
        persist.read_model_file(plain, "k")
    assert "must never run" not in capsys.readouterr().out
    other = tmp_path / "sd.pt"
    torch.save({"w": torch.zeros(2)}, other)
    with pytest.raises(ValueError, match="no 'bdi_ppl-model' header"):
        persist.read_model_file(other, "k")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        persist.read_model_file(tmp_path / "none.pt", "k")


def test_only_known_objects_are_written(tmp_path):
    with pytest.raises(TypeError, match=r"payload\['f'\]: a function cannot be saved"):
        persist.write_model_file(tmp_path / "f.pt", "k", {"f": lambda: 0})
    with pytest.raises(TypeError, match="object array"):
        persist.encode(np.array([object()]))
