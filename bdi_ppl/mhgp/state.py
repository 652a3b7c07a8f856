r"""The fitted state of an :class:`~bdi_ppl.mhgp.MHGP`: its data and closed-form variational factors, in one object.

An MHGP's *parameters* (kernel hyperparameters, :math:`\mu_0`, :math:`\beta`, the homoscedastic noise, and
:math:`\boldsymbol\Lambda` of :math:`q(\mathbf g)` (4.23)–(4.25)) are ``PyroParam`` s / ``PyroSample`` s of the module:
the M-step moves them by gradient, and a prior can be put on any of them. Everything else a fit determines is an
:class:`MHGPState`, the model's ``state_`` (``None`` before :meth:`~bdi_ppl.mhgp.MHGP.fit` or ``setup``):

* the data ``S [N, Q]``, ``A [N, D]`` (float64 tensors) and the optional assignment groups (``groups [N]``, with
  ``z_weights [N] = 1/|group|``);
* :math:`q(\mathbf Z)`: responsibilities ``r [N, M]`` (B.6)–(B.10);
* :math:`q(\mathbf v)`: ``Beta(beta_a, beta_b)`` of the first ``M − 1`` sticks (B.1), :math:`v_M = 1`;
* :math:`q(\mathbf f)` is collapsed (the optimum (B.2)–(B.4) for the current ``r`` and :math:`q(\mathbf g)`), so
  it is stored only as where the Nyström split puts its inducing inputs: ``piv_f`` (per component) and ``piv_g``
  (``None`` entries: the exact dense path);
* with the SVI engine, its sparse factors ``sparse`` (q(u) of every GP at its inducing inputs, q(v));
* the record of the fit: ``history`` (the bound after each loop's E-step), ``start_names`` / ``restart_bounds``
  (each start compared), ``warm_bounds`` (the warm start's uni-modal fits) and ``unimodal`` (their cached values).

:meth:`~bdi_ppl.mhgp.MHGP.posterior` gives every factor's moments (q(f) and q(g) included) as numpy arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

__all__ = ["MHGPState"]


@dataclass
class MHGPState:
    """Data and closed-form factors of one fit (see the module docstring); ``r``, ``beta_a``, ``beta_b`` are set by
    the initialisation (C.2.1) and then by the E-step."""

    S: torch.Tensor
    A: torch.Tensor
    groups: torch.Tensor | None = None
    z_weights: torch.Tensor | None = None
    r: torch.Tensor | None = None
    beta_a: torch.Tensor | None = None
    beta_b: torch.Tensor | None = None
    piv_f: list[torch.Tensor | None] | None = None
    piv_g: torch.Tensor | None = None
    history: list[float] = field(default_factory=list)
    n_iter: int = 0
    start_names: list[str] = field(default_factory=list)
    restart_bounds: list[float] = field(default_factory=list)
    warm_bounds: dict[float, float] = field(default_factory=dict)
    unimodal: dict | None = None
    sparse: object | None = None  # the SVI engine's factors (bdi_ppl.mhgp.svi.bound.SparseState), or None

    @property
    def num_points(self) -> int:
        """``N``, the number of training rows."""
        return int(self.S.shape[0])

    @property
    def num_groups(self) -> int | None:
        """The number of assignment groups (``None``: one assignment per point, (4.16)); labelled ``0 … G − 1``."""
        return None if self.groups is None else int(self.groups.max()) + 1

    @property
    def num_units(self) -> int:
        """The number of assignments: groups with ``groups``, else points."""
        return self.num_points if self.groups is None else self.num_groups

    def snapshot(self) -> tuple:
        """What a restart must restore: the factors, the pivots and the fit record (tensors are replaced, never
        changed in place, by the E-step, so references suffice)."""
        return (self.r, self.beta_a, self.beta_b, list(self.history), self.n_iter, self.piv_f, self.piv_g)

    def restore(self, snap: tuple) -> None:
        """Undo to a :meth:`snapshot`."""
        self.r, self.beta_a, self.beta_b, self.history, self.n_iter, self.piv_f, self.piv_g = snap
