"""Attribute views of an :class:`~bdi_ppl.mhgp.MHGP`'s fitted state: ``m.r`` reads (and sets) ``m.state_.r``, and so
on, so that code written against the fitted attributes keeps working while the state lives in one object
(:class:`~bdi_ppl.mhgp.state.MHGPState`)."""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["state_view"]


def state_view(field: str, default: Callable[[], object] | None = None, doc: str | None = None) -> property:
    """A property that reads and sets ``state_.<field>``. Before the model has data it reads ``default()`` (``None``
    without one) and refuses to be set."""

    def get(model):
        if model.state_ is None:
            return None if default is None else default()
        return getattr(model.state_, field)

    def put(model, value) -> None:
        model._check_fitted()
        setattr(model.state_, field, value)

    return property(get, put, doc=doc or f"``state_.{field}`` (see :class:`~bdi_ppl.mhgp.state.MHGPState`).")
