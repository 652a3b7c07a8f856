"""Objectives and plumbing shared beyond one model: DART's disturbance update (2.8), the ArviZ plumbing shared by
the exports (``arviz_common``) and SBC's rank statistics (``sbc_ranks``). MHGP's own bound, engine and diagnostics
(its thesis ELBO as a Pyro loss, :class:`~bdi_ppl.mhgp.collapsed.bound.ThesisELBO`, among them) are in
:mod:`bdi_ppl.mhgp`; the chapter-3 models' ArviZ export is :mod:`bdi_ppl.models.arviz_export`."""

from __future__ import annotations

from bdi_ppl.inference.dart import dart_covariance

__all__ = ["dart_covariance"]
