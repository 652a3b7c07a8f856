"""Generative models as PyroModules: the chapter-3 precision (speed) estimator, ensemble / MLP / CVAE policies,
ThriftyDAgger's Q-function, the collision risk of (3.4) and their ArviZ export (``arviz_export``). The chapter-4
mixture of GPs with log-GP noise is the package :mod:`bdi_ppl.mhgp`; ``MHGP`` is re-exported here."""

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
