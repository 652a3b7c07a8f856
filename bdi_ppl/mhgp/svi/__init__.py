"""The SVI engine of :class:`~bdi_ppl.mhgp.MHGP`, beside the collapsed one: an uncollapsed sparse variational family
(:mod:`~bdi_ppl.mhgp.svi.family`: inducing variables for every GP, whitened), its bound with q(Z) collapsed by a
log-sum-exp and an unbiased minibatch estimate (:mod:`~bdi_ppl.mhgp.svi.bound`), the engine that fits it on
minibatches (:mod:`~bdi_ppl.mhgp.svi.engine`: Adam on the hyperparameters, natural-gradient steps on the components'
q(u) and on q(v)) and its predictor (:mod:`~bdi_ppl.mhgp.svi.predict`). ``MHGP(..., engine=SVIEngine())``."""

from __future__ import annotations

from bdi_ppl.mhgp.svi.engine import SVIEngine

__all__ = ["SVIEngine"]
