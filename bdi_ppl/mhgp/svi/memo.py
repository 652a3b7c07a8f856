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
class Memo:
    """The memo of the conjugate updates: per batch of the fixed partition, each component's statistics
    (:func:`~bdi_ppl.mhgp.svi.family.conjugate_stats`) and the batch's q(Z) counts ``[M]``, and their totals."""

    batches: list
    resp: torch.Tensor | None = None  # [U, M] each unit's q(Z) at its last visit
    stats: list = field(default_factory=list)  # [K] of [M] of (prec [D, P, P], shift [D, P])
    counts: list = field(default_factory=list)  # [K] of [M]
    total: list | None = None
    total_counts: torch.Tensor | None = None
    g_stats: list = field(default_factory=list)  # [K] of (prec [D, P, P], shift [D, P]): the noise GP's sites
    g_total: tuple | None = None
    g_step: float = 1.0  # a revisited batch's noise sites move this far towards their new values

    @staticmethod
    def _g_batch(model, t, r_rows: torch.Tensor, Y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        rss = (r_rows.T[:, :, None] * ((Y[None] - t.mean_f.detach()) ** 2 + t.var_f.detach())).sum(0)  # [B, D]
        prec, shift = noise_sites(t.mean_g.detach(), t.var_g.detach(), rss, model.mu0.detach())
        return site_stats(t.parts_g.A.detach(), prec, shift)

    def add_g(self, model, t, r_rows: torch.Tensor, Y: torch.Tensor) -> None:
        new = self._g_batch(model, t, r_rows, Y)
        self.g_stats.append(new)
        self.g_total = new if self.g_total is None else (self.g_total[0] + new[0], self.g_total[1] + new[1])

    def replace_g(self, model, k: int, t, r_rows: torch.Tensor, Y: torch.Tensor) -> None:
        (P_old, h_old), (P, h) = self.g_stats[k], self._g_batch(model, t, r_rows, Y)
        rho = self.g_step
        P, h = P_old + rho * (P - P_old), h_old + rho * (h - h_old)
        self.g_total = (self.g_total[0] - P_old + P, self.g_total[1] - h_old + h)
        self.g_stats[k] = (P, h)

    def apply_g(self, q: SparseState) -> None:
        q.g = from_natural(q.g.Z, *self.g_total)

    @staticmethod
    def _batch(t, r_rows: torch.Tensor, Y: torch.Tensor) -> list:
        out = []
        for m, (p, rows) in enumerate(zip(t.parts_f, t.rows_f, strict=True)):
            b = r_rows[:, m:m + 1] * t.e_inv.detach()
            out.append(conjugate_stats(p.A.detach(), b if rows is None else b[rows], Y if rows is None else Y[rows]))
        return out

    def add(self, t, r_rows: torch.Tensor, Y: torch.Tensor, counts: torch.Tensor) -> None:
        new = self._batch(t, r_rows, Y)
        self.stats.append(new)
        self.counts.append(counts)
        if self.total is None:
            self.total = [(P.clone(), h.clone()) for P, h in new]
            self.total_counts = counts.clone()
        else:
            self.total = [(P0 + P, h0 + h) for (P0, h0), (P, h) in zip(self.total, new, strict=True)]
            self.total_counts = self.total_counts + counts

    def replace(self, k: int, t, r_rows: torch.Tensor, Y: torch.Tensor, counts: torch.Tensor) -> None:
        new = self._batch(t, r_rows, Y)
        self.total = [(T - P_old + P, h_tot - h_old + h) for (T, h_tot), (P_old, h_old), (P, h)
                      in zip(self.total, self.stats[k], new, strict=True)]
        self.total_counts = self.total_counts - self.counts[k] + counts
        self.stats[k], self.counts[k] = new, counts

    def apply(self, model, q: SparseState) -> None:
        """Each component's q(u) at the optimum for the totals (B.2)–(B.4), q(v) at (B.12)–(B.14)."""
        q.f = [from_natural(qf.Z, P, h) for qf, (P, h) in zip(q.f, self.total, strict=True)]
        if model.num_components > 1:
            q.beta_a, q.beta_b = update_sticks(self.total_counts.clamp_min(0.0)[None], model.beta.detach())
