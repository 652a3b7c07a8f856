"""The collapsed engine of :class:`~bdi_ppl.mhgp.MHGP`: variational EM with q(f) at its closed-form optimum
(Appendix B), in files that build on each other in this order: :mod:`~bdi_ppl.mhgp.collapsed.linalg` (Cholesky
primitives with hand-written backward passes), :mod:`~bdi_ppl.mhgp.collapsed.terms` (the bound's terms, dense),
:mod:`~bdi_ppl.mhgp.collapsed.lowrank` (the Nyström/Titsias factors), :mod:`~bdi_ppl.mhgp.collapsed.grams` (a model's
Grams and q(g) on its pivots), :mod:`~bdi_ppl.mhgp.collapsed.cavi` (closed-form updates (B.2)–(B.14)),
:mod:`~bdi_ppl.mhgp.collapsed.bound` (the bound (B.15)–(B.17) and
:class:`~bdi_ppl.mhgp.collapsed.bound.ThesisELBO`, its Pyro loss) and :mod:`~bdi_ppl.mhgp.collapsed.em` (the E-step,
the safeguarded M-step, restarts: :func:`~bdi_ppl.mhgp.collapsed.em.run_em`)."""
