"""The kernels of :class:`~bdi_ppl.mhgp.MHGP` (any GPyTorch kernel; C.2.1's unit-variance RBF or the default
``ScaleKernel(RBFKernel)``), with raw parameters under an ``exp`` constraint so that ``raw_lengthscale`` is
``log lengthscale``."""

from __future__ import annotations

import copy
from collections.abc import Sequence

import gpytorch
import torch

__all__ = ["exp_positive", "default_kernel", "unit_rbf", "component_kernels"]


def exp_positive() -> gpytorch.constraints.Positive:
    """A positivity constraint whose raw value is the log of the value."""
    return gpytorch.constraints.Positive(transform=torch.exp, inv_transform=torch.log)


def default_kernel() -> gpytorch.kernels.Kernel:
    """``ScaleKernel(RBFKernel)`` (outputscale and lengthscale initialised by C.2.1's rules at ``setup``)."""
    return gpytorch.kernels.ScaleKernel(
        gpytorch.kernels.RBFKernel(lengthscale_constraint=exp_positive()),
        outputscale_constraint=exp_positive(),
    )


def unit_rbf() -> gpytorch.kernels.Kernel:
    """The thesis's kernel (C.2.1): a unit-variance RBF, ``k(x, y) = exp(−‖x − y‖² / (2ω²))``
    (``raw_lengthscale`` is ``log ω``)."""
    return gpytorch.kernels.RBFKernel(lengthscale_constraint=exp_positive())


def component_kernels(kernel: gpytorch.kernels.Kernel | Sequence[gpytorch.kernels.Kernel] | None,
                      M: int) -> list[gpytorch.kernels.Kernel]:
    """``M`` kernels for the components: ``None`` the default kernel each, one kernel deep-copied per component,
    or a sequence of ``M`` kernels."""
    if kernel is None:
        return [default_kernel() for _ in range(M)]
    if isinstance(kernel, gpytorch.kernels.Kernel):
        return [copy.deepcopy(kernel) for _ in range(M)]
    kernels = list(kernel)
    if len(kernels) != M or not all(isinstance(k, gpytorch.kernels.Kernel) for k in kernels):
        raise ValueError(f"kernel must be a GPyTorch kernel or a sequence of {M} of them")
    return kernels
