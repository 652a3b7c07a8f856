"""Explicit randomness: every entry point takes a seed and derives child generators from it."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["as_generator", "spawn", "torch_generator", "child_seed"]

SeedLike = int | np.random.SeedSequence | np.random.Generator | None


def as_generator(seed: SeedLike) -> np.random.Generator:
    """A ``numpy`` Generator from an int, a SeedSequence or a Generator (returned as is)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and not isinstance(seed, (int, np.integer, np.random.SeedSequence)):
        raise TypeError(f"seed must be an int, SeedSequence or Generator; got {type(seed).__name__}")
    return np.random.default_rng(seed)


def spawn(seed: SeedLike, n: int) -> list[np.random.Generator]:
    """``n`` independent child generators (``SeedSequence.spawn``)."""
    if isinstance(seed, np.random.Generator):
        return list(seed.spawn(n))
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return [np.random.default_rng(c) for c in ss.spawn(n)]


def child_seed(rng: np.random.Generator) -> int:
    """A 63-bit integer seed drawn from ``rng`` (for libraries that want an int)."""
    return int(rng.integers(0, 2**63 - 1))


def torch_generator(rng: np.random.Generator) -> torch.Generator:
    """A ``torch.Generator`` seeded from ``rng``."""
    g = torch.Generator()
    g.manual_seed(child_seed(rng))
    return g
