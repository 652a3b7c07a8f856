"""Fixtures of the loop tests."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def aperture():
    from bdi_ppl.envs import make_task
    from bdi_ppl.envs.experts import make_expert

    env = make_task("aperture")
    return env, make_expert("aperture", np.random.default_rng(0))
