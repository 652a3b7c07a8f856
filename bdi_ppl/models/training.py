"""The SVI training loop every neural model of the package uses (:func:`train_elbo`: Adam on
``Trace_ELBO().differentiable_loss`` or a plain-torch copy of the same loss, early stopping on the training loss or
on held-out groups with their best weights restored) and the single-thread context the fits run in. Re-exported
by :mod:`bdi_ppl.models.nets`."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import pyro
import torch
from pyro.infer import Trace_ELBO
from pyro.nn import PyroModule

__all__ = ["FitReport", "train_elbo", "train_lbfgs", "single_thread"]


@contextlib.contextmanager
def single_thread() -> Iterator[None]:
    """Run torch single-threaded, restoring the previous thread count after.

    The package's networks are tiny (2 × 64): intra-op threads gain nothing and, on a busy 2-core
    machine, cost 2-5× in synchronisation, so every fit runs inside this context.
    """
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(old)


@dataclass
class FitReport:
    """What a fit did: epochs run, final epoch loss (per datum), wall time in seconds; with held-out validation
    (:func:`train_elbo`'s ``validation``) also each group's held-out loss per epoch and the epoch whose weights
    it kept (0-based)."""

    epochs: int
    loss: float
    seconds: float
    losses: list[float]
    validation_losses: list[list[float]] | None = None
    best_epochs: list[int] | None = None


def train_elbo(
    model: PyroModule,
    guide: Callable,
    batches: Callable[[], Iterator[tuple]],
    *,
    n_total: int,
    lr: float,
    weight_decay: float,
    max_epochs: int,
    patience: int = 20,
    rel_tol: float = 1e-3,
    fast_loss: Callable[..., torch.Tensor] | None = None,
    batch_scale: float = 1.0,
    elbo: pyro.infer.ELBO | None = None,
    on_epoch: Callable[[int], None] | None = None,
    min_epochs: int = 0,
    validation: Callable[[], torch.Tensor] | None = None,
    keep: Sequence[torch.Tensor] | None = None,
) -> FitReport:
    """Minimise ``−ELBO · batch_scale / n_total`` by ``torch.optim.Adam(lr, weight_decay)`` over
    minibatches. ``batch_scale = 1`` gives the per-datum mean loss (the usual BC convention);
    ``batch_scale = B`` gives the minibatch *sum* of (3.2). The scale fixes how strongly Adam's
    (L2-coupled) ``weight_decay`` acts relative to the data term.

    :param batches: called once per epoch; yields argument tuples for ``model`` / ``guide``.
    :param n_total: number of training points (the loss is divided by it).
    :param max_epochs: epoch budget; training stops earlier when the epoch loss has not improved by
        ``rel_tol`` (relative, or absolutely if the loss is near 0) for ``patience`` epochs.
    :param fast_loss: optional plain-torch ``−ELBO(args) / n_total`` used instead of the Pyro
        ``elbo`` (3-10× faster on small networks). Callers pass it only where it is the same estimator:
        with the empty guide (no latent sites: the ELBO *is* the log-likelihood) or, for the CVAE, the
        mean-field ELBO with the same reparameterised draw; each model's tests check the two agree.
    :param on_epoch: optional ``epoch -> None`` hook called before each epoch (e.g. KL annealing).
    :param min_epochs: epochs before early stopping may trigger.
    :param elbo: the Pyro ELBO (default ``Trace_ELBO()``).
    :param validation: optional ``() -> losses [G]``: the held-out loss of each of ``G`` independently trained
        groups of weights (an ensemble's heads), evaluated after every epoch. With it, the stopping rule reads the
        held-out losses instead of the training loss: a group has improved when its held-out loss fell by
        ``rel_tol`` (as above) below its best, and the fit stops when no group has improved for ``patience``
        epochs; at the end every group's weights are those of its own best held-out epoch (early stopping with the
        best weights restored).
    :param keep: with ``validation``, the tensors to restore (default: the model's and the guide's parameters),
        each with the groups on its leading dimension (``[G, ...]``, as :class:`BatchedLinear`'s weights).
    """
    elbo = Trace_ELBO() if elbo is None else elbo
    params = list(model.parameters())
    if isinstance(guide, torch.nn.Module):
        params += list(guide.parameters())
    use_fast = fast_loss is not None
    opt = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, fused=True)
    best, since, losses = math.inf, 0, []
    held = _HeldOut(validation, params if keep is None else list(keep)) if validation is not None else None
    t0 = time.perf_counter()
    with single_thread():
        for epoch in range(max_epochs):
            if on_epoch is not None:
                on_epoch(epoch)
            tot, cnt = 0.0, 0.0
            for args in batches():
                opt.zero_grad()
                if use_fast:
                    loss = fast_loss(*args) * batch_scale
                else:
                    loss = elbo.differentiable_loss(model, guide, *args) * (batch_scale / n_total)
                loss.backward()
                opt.step()
                tot += loss.item()
                cnt += batch_scale
            ep = tot / max(cnt, 1)
            losses.append(ep)
            if held is not None:
                improved = held.step(epoch, rel_tol)
            else:  # the training loss's rule (unchanged: within min_epochs the reference follows the loss)
                improved = epoch < min_epochs or not math.isfinite(best) or ep < best - rel_tol * max(abs(best), 1.0)
                if improved:
                    best = ep
            if epoch < min_epochs or improved:
                since = 0
            else:
                since += 1
                if since >= patience:
                    break
        if held is not None:
            held.restore()
    report = FitReport(epochs=len(losses), loss=losses[-1], seconds=time.perf_counter() - t0, losses=losses)
    if held is not None:
        report.validation_losses, report.best_epochs = held.history, held.best_epoch.tolist()
    return report


def train_lbfgs(loss: Callable[[], torch.Tensor], params: Sequence[torch.Tensor], *, max_iter: int,
                weight_decay: float = 0.0, tolerance_grad: float = 1e-7, tolerance_change: float = 1e-12,
                history_size: int = 50) -> FitReport:
    """Minimise the full-batch ``loss() + ½ · weight_decay · ‖θ‖²`` (the objective whose gradient Adam's coupled
    ``weight_decay`` follows) by L-BFGS with a strong-Wolfe line search (``torch.optim.LBFGS``), until the largest
    gradient entry is below ``tolerance_grad``, a step changes the loss or the parameters by less than
    ``tolerance_change``, or after ``max_iter`` iterations. Unlike minibatch Adam it has no learning rate and stops at
    a stationary point of the objective, not on a plateau of its epoch loss.

    :returns: a :class:`FitReport` whose ``epochs`` are the loss evaluations and ``losses`` their values.
    """
    params = list(params)
    opt = torch.optim.LBFGS(params, lr=1.0, max_iter=max_iter, max_eval=max_iter * 5 // 4,
                            tolerance_grad=tolerance_grad, tolerance_change=tolerance_change,
                            history_size=history_size, line_search_fn="strong_wolfe")
    losses: list[float] = []

    def closure() -> torch.Tensor:
        opt.zero_grad()
        value = loss()
        if weight_decay > 0:
            value = value + 0.5 * weight_decay * sum((p * p).sum() for p in params)
        value.backward()
        losses.append(float(value.detach()))
        return value

    t0 = time.perf_counter()
    with single_thread():
        opt.step(closure)
    return FitReport(epochs=len(losses), loss=losses[-1], seconds=time.perf_counter() - t0, losses=losses)


class _HeldOut:
    """:func:`train_elbo`'s held-out bookkeeping: per group (an ensemble's head) the best held-out loss, its epoch
    and a copy of the group's slice of every kept tensor at that epoch."""

    def __init__(self, validation: Callable[[], torch.Tensor], keep: Sequence[torch.Tensor]):
        self.validation, self.keep = validation, list(keep)
        with torch.no_grad():
            first = validation()
        g = first.shape[0] if first.dim() == 1 else 0
        if g == 0 or any(p.dim() == 0 or p.shape[0] != g for p in self.keep):
            raise ValueError(f"validation must return one loss per group [G] and every kept tensor must have the G "
                             f"groups on its leading dimension; got losses of shape {tuple(first.shape)} and tensors "
                             f"of shapes {[tuple(p.shape) for p in self.keep]}")
        self.best = torch.full((g,), math.inf, dtype=torch.float64)  # the tolerance's reference (improvements)
        self.lowest = torch.full((g,), math.inf, dtype=torch.float64)  # the lowest held-out loss seen
        self.best_epoch = torch.full((g,), -1, dtype=torch.long)
        self.saved = [p.detach().clone() for p in self.keep]
        self.history: list[list[float]] = []

    def step(self, epoch: int, rel_tol: float) -> bool:
        """Evaluate after ``epoch``; keep each group's weights where its loss is the lowest so far; True if some
        group improved by the tolerance."""
        with torch.no_grad():
            v = self.validation().detach().double()
            self.history.append(v.tolist())
            lower = torch.isfinite(v) & (v < self.lowest)
            if bool(lower.any()):
                self.lowest = torch.where(lower, v, self.lowest)
                self.best_epoch[lower] = epoch
                for s, p in zip(self.saved, self.keep, strict=True):
                    s[lower] = p.detach()[lower]
            improved = torch.isfinite(v) & (~torch.isfinite(self.best) | (v < self.best - rel_tol * self.best.abs()
                                                                               .clamp(min=1.0)))
            self.best = torch.where(improved, v, self.best)
        return bool(improved.any())

    def restore(self) -> None:
        """Every group's weights back to those of its lowest held-out epoch (a group that never had a finite held-out
        loss keeps its last)."""
        with torch.no_grad():
            seen = self.best_epoch >= 0
            for s, p in zip(self.saved, self.keep, strict=True):
                p[seen] = s[seen]
