"""Generative models as PyroModules: the stick-breaking mixture of GPs with log-GP noise (chapter 4),
the precision (speed) estimator, ensemble / MLP / CVAE policies, ThriftyDAgger's Q-function, and the
collision risk of (3.4)."""

from __future__ import annotations

from bdi_ppl.mhgp.model import MHGP
from bdi_ppl.models.cvae import CVAEPolicy
from bdi_ppl.models.ensemble import EnsemblePolicy
from bdi_ppl.models.mlp import MLPPolicy
from bdi_ppl.models.precision import PrecisionEstimator
from bdi_ppl.models.qfunction import QFunction
from bdi_ppl.models.risk import CollisionRisk, UncertaintyRisk

__all__ = ["MHGP", "PrecisionEstimator", "EnsemblePolicy", "MLPPolicy", "CVAEPolicy", "QFunction",
           "CollisionRisk", "UncertaintyRisk"]
