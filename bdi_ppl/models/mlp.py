"""Single-network BC policy (BC and DART of Table C.4; HG-DAgger / BC / DAgger of Tables A.3, A.4, A.6
via constructor arguments).

A deterministic MLP ``π(s) = f(s)`` trained by the squared-error BC objective (2.2)–(2.3), written as
the Pyro model ``a ~ N(f(s), ½ I)`` of :class:`~bdi_ppl.models.ensemble.BatchedPolicy` with one head.
:meth:`MLPPolicy.predict` returns variance **zeros**: the network is a point estimate and carries no
uncertainty (DART estimates its disturbance from the policy's *errors* instead, see
:func:`bdi_ppl.inference.dart.dart_covariance`). States and actions are standardised inside.

Table C.4 (defaults): Adam lr 1e-2, weight decay 1e-5, 2 × 64 Tanh, minibatch 128.
Table A.6 (HG-DAgger): ``MLPPolicy(activation="hardswish", lr=1e-3, batch_size=100)``.

>>> import numpy as np
>>> s = np.linspace(-1, 1, 64)[:, None]
>>> pi = MLPPolicy(max_epochs=30, seed=0).fit(s, 2 * s)
>>> bool(abs(pi.act(np.array([0.5]))[0] - 1.0) < 0.2)
True
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bdi_ppl.models.ensemble import BatchedPolicy
from bdi_ppl.models.saving import register

__all__ = ["MLPPolicy"]


@register
class MLPPolicy(BatchedPolicy):
    """One MLP trained by BC; arguments as :class:`~bdi_ppl.models.ensemble.BatchedPolicy` (no
    ``heads``/``bootstrap``: one head on all data)."""

    def __init__(
        self,
        hidden: Sequence[int] = (64, 64),
        activation: str = "tanh",
        lr: float = 1e-2,
        weight_decay: float = 1e-5,
        batch_size: int = 128,
        max_epochs: int = 300,
        patience: int = 30,
        warm_start: bool = False,
        seed: int = 0,
        constant_actions: str = "exact",
        binary_actions: str = "threshold",
        input_std_floor: float = 0.0,
        validation: float = 0.0,
        action_noise: str = "constant",
        noise_floor: float = 0.25,
        optimizer: str = "adam",
    ):
        super().__init__(1, hidden, activation, lr, weight_decay, batch_size, max_epochs, patience,
                         bootstrap=False, warm_start=warm_start, seed=seed, constant_actions=constant_actions,
                         binary_actions=binary_actions, input_std_floor=input_std_floor, validation=validation,
                         action_noise=action_noise, noise_floor=noise_floor, optimizer=optimizer)

    def predict(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Action ``[N, D]`` (as :meth:`act`) and a zero variance ``[N, D]`` (a deterministic point-estimate
        policy)."""
        mean = self.heads_predict(states)[0]
        return self._snap(mean), np.zeros_like(mean)
