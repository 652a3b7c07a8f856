"""Small hand-made policies, gates and methods for the loop bookkeeping tests."""

from __future__ import annotations

import numpy as np

from bdi_ppl.data import Demonstrations


class ExpertPolicy:
    """A 'learned' policy that is the noiseless expert (so test episodes succeed)."""

    def __init__(self, expert) -> None:
        self.expert = expert

    def reset(self, rng=None) -> None:
        pass

    def act(self, state):
        return self.expert.nominal_action(state)

    def predict(self, states):
        mean = np.stack([self.expert.nominal_action(s) for s in states])
        return mean, np.full_like(mean, 0.01)


class WallPolicy:
    """Drives straight up at full speed: fails quickly on every task."""

    def reset(self, rng=None) -> None:
        pass

    def act(self, state):
        return np.array([0.0, 5.0])

    def predict(self, states):
        return np.tile([0.0, 5.0], (len(states), 1)), np.zeros((len(states), 2))


class ConstantDisturbance:
    """A disturbance method: fit returns ``policy_factory()``, σ²_{k+1} = ``variance``."""

    def __init__(self, policy_factory, variance: float) -> None:
        self.policy_factory, self.variance = policy_factory, variance
        self.fits: list[int] = []

    def fit(self, demos: Demonstrations, rng):
        self.fits.append(demos.num_transitions)
        return self.policy_factory()

    def next_disturbance(self, policy, previous, new_demos):
        return lambda s: np.full(2, self.variance)


class ScriptedGate:
    """Expert mode on steps where ``t % period < on`` (a known switch pattern)."""

    def __init__(self, period: int, on: int) -> None:
        self.period, self.on, self.t = period, on, 0

    def reset(self) -> None:
        self.t = 0

    def __call__(self, state) -> bool:
        mode = self.t % self.period < self.on
        self.t += 1
        return mode


class GateMethod:
    """An on-policy method with a fixed policy and a gate factory."""

    def __init__(self, policy_factory, gate_factory) -> None:
        self.policy_factory, self.gate_factory = policy_factory, gate_factory
        self.fit_sizes: list[int] = []
        self.rollout_sizes: list[int | None] = []

    def fit(self, demos, robot_rollouts, rng):
        self.fit_sizes.append(demos.num_transitions)
        self.rollout_sizes.append(None if robot_rollouts is None else robot_rollouts.num_transitions)
        assert demos.expert_mode.all()
        return self.policy_factory()

    def gate(self, iteration, policy, demos, expert, rng):
        return self.gate_factory()
