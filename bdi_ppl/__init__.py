"""bdi_ppl: risk-sensitive imitation learning as probabilistic programs.

Two learners from the thesis *Leveraging Human Risk Sensitivity for Enriching Imitation Learning*:
DP-OnIL (chapter 3, risk-gated on-policy learning) and MHGP-BDI (chapter 4, Bayesian disturbance
injection with a stick-breaking mixture of GPs and a log-GP heteroscedastic disturbance).
"""

from __future__ import annotations

__version__ = "0.1.0"

from bdi_ppl.data import Demonstrations, position_speed

__all__ = ["Demonstrations", "position_speed", "__version__"]
