"""The SVI engine's memo (:class:`~bdi_ppl.mhgp.svi.engine.SVIEngine`): per batch of its fixed partition, each
component's conjugate statistics, the noise GP's sites and the q(Z) counts, their totals, and the factors at the
optimum for the totals (memoized variational inference, Hughes & Sudderth 2013)."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from bdi_ppl.mhgp.collapsed.cavi import update_sticks
from bdi_ppl.mhgp.svi.bound import SparseState
from bdi_ppl.mhgp.svi.family import conjugate_stats, from_natural, noise_sites, site_stats

__all__ = ["Memo"]


@dataclass
class _Sums:
    """Per batch a list of tensors and their running total over all batches."""

    per_batch: list = field(default_factory=list)  # [K] of [T] tensors
    total: list | None = None  # [T] tensors

    def add(self, new: list) -> None:
        self.per_batch.append(new)
        self.total = [t.clone() for t in new] if self.total is None else [a + b for a, b in zip(self.total, new,
                                                                                                 strict=True)]

    def replace(self, k: int, new: list, step: float | None = None) -> None:
        """Batch ``k``'s tensors become ``new`` (with ``step``: move that far from the old ones towards them)."""
        old = self.per_batch[k]
        if step is not None:
            new = [o + step * (n - o) for o, n in zip(old, new, strict=True)]
        self.total = [t - o + n for t, o, n in zip(self.total, old, new, strict=True)]
        self.per_batch[k] = new


@dataclass
class Memo:
    """The memo of the conjugate updates: per batch of the fixed partition, each component's statistics
    (:func:`~bdi_ppl.mhgp.svi.family.conjugate_stats`), the batch's q(Z) counts ``[M]`` and the noise GP's sites
    (:func:`~bdi_ppl.mhgp.svi.family.noise_sites`), with their totals; ``resp [U, M]``: each unit's q(Z) at its
    last visit."""

    batches: list
    resp: torch.Tensor
    g_step: float = 1.0  # a revisited batch's noise sites move this far towards their new values
    f: _Sums = field(default_factory=_Sums)  # per component its (prec [D, P, P], shift [D, P]), flattened
    counts: _Sums = field(default_factory=_Sums)
    g: _Sums = field(default_factory=_Sums)

    @staticmethod
    def _f_stats(t, r_rows: torch.Tensor, Y: torch.Tensor) -> list:
        out = []
        for m, (p, rows) in enumerate(zip(t.parts_f, t.rows_f, strict=True)):
            b = r_rows[:, m:m + 1] * t.e_inv.detach()
            out += conjugate_stats(p.A.detach(), b if rows is None else b[rows], Y if rows is None else Y[rows])
        return out

    @staticmethod
    def _g_stats(model, t, r_rows: torch.Tensor, Y: torch.Tensor) -> list:
        rss = (r_rows.T[:, :, None] * ((Y[None] - t.mean_f.detach()) ** 2 + t.var_f.detach())).sum(0)  # [B, D]
        prec, shift = noise_sites(t.mean_g.detach(), t.var_g.detach(), rss, model.mu0.detach())
        return list(site_stats(t.parts_g.A.detach(), prec, shift))

    def add(self, t, r_rows: torch.Tensor, Y: torch.Tensor, counts: torch.Tensor) -> None:
        self.f.add(self._f_stats(t, r_rows, Y))
        self.counts.add([counts])

    def replace(self, k: int, t, r_rows: torch.Tensor, Y: torch.Tensor, counts: torch.Tensor) -> None:
        self.f.replace(k, self._f_stats(t, r_rows, Y))
        self.counts.replace(k, [counts])

    def add_g(self, model, t, r_rows: torch.Tensor, Y: torch.Tensor) -> None:
        self.g.add(self._g_stats(model, t, r_rows, Y))

    def replace_g(self, model, k: int, t, r_rows: torch.Tensor, Y: torch.Tensor) -> None:
        self.g.replace(k, self._g_stats(model, t, r_rows, Y), step=self.g_step)

    def apply(self, model, q: SparseState) -> None:
        """Each component's q(u) at the optimum for the totals (B.2)–(B.4), q(v) at (B.12)–(B.14)."""
        P, h = self.f.total[0::2], self.f.total[1::2]
        q.f = [from_natural(qf.Z, P_m, h_m) for qf, P_m, h_m in zip(q.f, P, h, strict=True)]
        if model.num_components > 1:
            q.beta_a, q.beta_b = update_sticks(self.counts.total[0].clamp_min(0.0)[None], model.beta.detach())

    def apply_g(self, q: SparseState) -> None:
        q.g = from_natural(q.g.Z, *self.g.total)
