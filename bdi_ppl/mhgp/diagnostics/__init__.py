"""Posterior diagnostics of a fitted :class:`~bdi_ppl.mhgp.MHGP`: the ArviZ export
(:mod:`~bdi_ppl.mhgp.diagnostics.arviz`, with prior draws from :mod:`~bdi_ppl.mhgp.diagnostics.prior`), a NUTS
reference on the same model (:mod:`~bdi_ppl.mhgp.diagnostics.nuts`, :mod:`~bdi_ppl.mhgp.diagnostics.nuts_problem`) and
its comparison with the variational posterior (:mod:`~bdi_ppl.mhgp.diagnostics.compare`), simulation-based calibration
(:mod:`~bdi_ppl.mhgp.diagnostics.sbc`) and exact leave-one-out refits for ``az.reloo``
(:mod:`~bdi_ppl.mhgp.diagnostics.reloo`). Imported on demand: ArviZ is slow to import."""
