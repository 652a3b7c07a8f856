"""Gates ``g(s)`` of the meta-policy (2.5): True = expert mode, False = auto mode.

* :class:`ThresholdGate` — ``g(s; χ) = 1[Risk(s) > χ]`` (3.5); DP-OnIL (with
  :class:`~bdi_ppl.models.risk.CollisionRisk`) and EnsembleDAgger (with
  :class:`~bdi_ppl.models.risk.UncertaintyRisk`). ``χ`` is fixed or calibrated to a quantile of the
  risk over the training states (default 0.8: the top 20 % are risky, section 3.5).
* :class:`RandomGate` — DAgger's ``g(s; δ_k) = 1[o_t ≤ δ_k]``, ``o_t ~ U(0, 1)``, ``δ_k = δ_0^k`` (2.6).
* :class:`OracleGate` — HG-DAgger: the expert decides (``expert.would_intervene(state)``).
* :class:`ThriftyGate` — ThriftyDAgger (Hoque et al. 2021): novelty + Q-risk switching with a
  switch-back (hysteresis) rule.
* :class:`AlwaysExpert` / :class:`NeverExpert` — BC data collection / pure robot roll-outs.
* :class:`HoldGate` — any gate with a minimum expert stretch: once it hands control to the expert, the expert keeps
  it for at least ``hold`` steps (not in the thesis, whose (3.5) decides per state; the registry's ``gate_hold``,
  default 0 = off).

All implement :class:`bdi_ppl.protocols.Gate` (``reset()``, ``__call__(state [Q]) -> bool``); gates
that need randomness hold an explicit ``np.random.Generator``.

>>> import numpy as np
>>> class R:
...     def risk(self, s): return s[:, 0]
>>> gate = ThresholdGate(R(), quantile=0.5).calibrate(np.arange(5.0)[:, None])
>>> gate.chi, gate(np.array([3.0])), gate(np.array([1.0]))
(2.0, True, False)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bdi_ppl.checks import check_number
from bdi_ppl.seeding import SeedLike, as_generator

__all__ = ["ThresholdGate", "RandomGate", "OracleGate", "ThriftyGate", "AlwaysExpert", "NeverExpert", "HoldGate"]


def _state(state: np.ndarray) -> np.ndarray:
    s = np.asarray(state, dtype=np.float64)
    if s.ndim != 1:
        raise ValueError(f"state must be a 1-D array [Q]; got shape {s.shape}")
    return s


def _quantile_arg(name: str, q: float) -> float:
    if isinstance(q, bool) or not isinstance(q, (int, float, np.integer, np.floating)) or not 0.0 <= float(q) <= 1.0:
        raise ValueError(f"{name} must be a number in [0, 1]; got {q!r}")
    return float(q)


def _states(name: str, states: np.ndarray) -> np.ndarray:
    s = np.asarray(states, dtype=np.float64)
    if s.ndim != 2 or s.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty [N, Q] array; got shape {s.shape}")
    return s


class ThresholdGate:
    """``g(s; χ) = 1[Risk(s) > χ]`` (3.5).

    :param risk_model: a :class:`~bdi_ppl.protocols.RiskModel`.
    :param chi: a fixed threshold ``χ``; if None, :meth:`calibrate` sets it.
    :param quantile: the quantile of training-state risk used as ``χ`` by :meth:`calibrate`
        (0.8 = "top 20 %" of the thesis).
    """

    def __init__(self, risk_model: object, chi: float | None = None, quantile: float = 0.8):
        if not hasattr(risk_model, "risk"):
            raise TypeError(f"risk_model must have a .risk(states) method; got {type(risk_model).__name__}")
        self.risk_model = risk_model
        self.quantile = _quantile_arg("quantile", quantile)
        self.fixed = chi is not None
        self.chi: float | None = None if chi is None else check_number("chi", chi, low=0.0)  # Risk(s) >= 0
        self.last_risk: float = float("nan")
        self.calibration: dict[str, float] = {}

    def calibrate(self, states: np.ndarray) -> ThresholdGate:
        """Set ``χ`` to the ``quantile`` of ``Risk`` over ``states [N, Q]`` (a fixed ``χ`` stays) and
        record where ``χ`` lies in that distribution (:attr:`calibration`: ``chi``, the share of the
        states above it, and the risk's 50 / 80 / 95 % quantiles, all in the risk model's units)."""
        r = np.asarray(self.risk_model.risk(_states("states", states)), dtype=np.float64)
        if not self.fixed:
            self.chi = float(np.quantile(r, self.quantile))
        q50, q80, q95 = np.quantile(r, [0.5, 0.8, 0.95])
        self.calibration = {"chi": float(self.chi), "share_above": float(np.mean(r > self.chi)),
                            "risk_q50": float(q50), "risk_q80": float(q80), "risk_q95": float(q95)}
        return self

    def reset(self) -> None:
        """Memoryless: nothing to reset."""

    def __call__(self, state: np.ndarray) -> bool:
        if self.chi is None:
            raise RuntimeError("ThresholdGate has no threshold: pass chi or call calibrate(states)")
        s = _state(state)
        if hasattr(self.risk_model, "risk_one"):  # single-state fast path (CollisionRisk, UncertaintyRisk)
            self.last_risk = float(self.risk_model.risk_one(s))
        else:
            self.last_risk = float(self.risk_model.risk(s[None, :])[0])
        return bool(self.last_risk > self.chi)


class RandomGate:
    """DAgger's stochastic gate (2.6): expert iff ``o_t ≤ δ_k`` with ``o_t ~ U(0, 1)``, ``δ_k = δ_0^k``.

    :param delta0: initial expert probability ``δ_0 ∈ [0, 1]``.
    :param iteration: DAgger iteration ``k ≥ 0`` (Algorithm 1 counts from ``k = 1``: ``δ_1 = δ_0``).
    :param rng: seed or ``np.random.Generator`` for ``o_t``.
    """

    def __init__(self, delta0: float, iteration: int, rng: SeedLike = None):
        self.delta0 = _quantile_arg("delta0", delta0)
        if not isinstance(iteration, (int, np.integer)) or iteration < 0:
            raise ValueError(f"iteration must be an int >= 0; got {iteration!r}")
        self.iteration = int(iteration)
        self.delta = self.delta0**self.iteration
        self.rng = as_generator(rng)

    def reset(self) -> None:
        """Memoryless: nothing to reset (the generator keeps streaming)."""

    def __call__(self, state: np.ndarray) -> bool:
        return bool(self.rng.uniform() <= self.delta)


class OracleGate:
    """HG-DAgger: the (algorithmic) expert decides when to take over.

    :param expert: a :class:`~bdi_ppl.protocols.Expert` (``would_intervene(state) -> bool``).
    """

    def __init__(self, expert: object):
        if not hasattr(expert, "would_intervene"):
            raise TypeError(f"expert must have .would_intervene(state); got {type(expert).__name__}")
        self.expert = expert

    def reset(self) -> None:
        """Memoryless: nothing to reset."""

    def __call__(self, state: np.ndarray) -> bool:
        return bool(self.expert.would_intervene(_state(state)))


class ThriftyGate:
    """ThriftyDAgger's gate (Hoque et al. 2021), with the thesis's quantile thresholds.

    In **robot mode** at state ``s`` (robot action ``a = π(s)``) it switches to the expert, for this
    very step, if

    .. math::  \\mathrm{Novelty}(s) = \\sigma^2_\\theta(s) > \\delta_h \\quad\\text{or}\\quad
               \\mathrm{Risk}(s, a) = 1 - Q(s, a) > \\beta_h .

    In **expert mode** it stays in expert mode for this step and switches back to the robot for the
    next step if (hysteresis)

    .. math::  \\|a^*(s) - \\pi(s)\\|^2 < \\delta_r \\quad\\text{and}\\quad \\mathrm{Risk}(s, \\pi(s)) < \\beta_r .

    The discrepancy term needs the expert's action: pass it as ``gate(state, expert_action=a)`` or give
    ``expert_action_fn``; without either, switch-back uses the risk condition alone. Thresholds
    (:meth:`calibrate` on the training data): ``δ_h``, ``β_h`` = ``novelty_quantile`` /
    ``risk_quantile`` quantiles of novelty / risk (0.8 ≈ the thesis's top 20 %), ``β_r`` = the
    ``switch_back_risk_quantile`` (0.5: the median, as ThriftyDAgger's ``switch2robot_thresh2``) and
    ``δ_r`` = the mean training discrepancy ``‖a* − π(s)‖²`` (ThriftyDAgger's ``switch2robot_thresh``).
    Counters: ``num_switch_novelty``, ``num_switch_risk``, ``num_switch_back``, ``expert_steps``.

    :param policy: ensemble policy (``act``, ``predict`` and ``uncertainty``).
    :param qfunction: :class:`~bdi_ppl.models.qfunction.QFunction` (``safety(states, actions)``).
    :param novelty_quantile: quantile for ``δ_h``.
    :param risk_quantile: quantile for ``β_h``.
    :param switch_back_risk_quantile: quantile for ``β_r``.
    :param expert_action_fn: optional ``state -> a*`` for the discrepancy rule.
    """

    def __init__(
        self,
        policy: object,
        qfunction: object,
        novelty_quantile: float = 0.8,
        risk_quantile: float = 0.8,
        switch_back_risk_quantile: float = 0.5,
        expert_action_fn: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        if not (hasattr(policy, "act") and hasattr(policy, "uncertainty")):
            raise TypeError(f"policy must have .act and .uncertainty; got {type(policy).__name__}")
        if not hasattr(qfunction, "safety"):
            raise TypeError(f"qfunction must have .safety(states, actions); got {type(qfunction).__name__}")
        self.policy, self.qfunction, self.expert_action_fn = policy, qfunction, expert_action_fn
        self.novelty_quantile = _quantile_arg("novelty_quantile", novelty_quantile)
        self.risk_quantile = _quantile_arg("risk_quantile", risk_quantile)
        self.switch_back_risk_quantile = _quantile_arg("switch_back_risk_quantile", switch_back_risk_quantile)
        self.delta_h: float | None = None
        self.beta_h: float | None = None
        self.beta_r: float | None = None
        self.delta_r: float = float("inf")
        self.expert_mode = False
        self.num_switch_novelty = self.num_switch_risk = self.num_switch_back = self.expert_steps = 0

    def _risk(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        return 1.0 - np.asarray(self.qfunction.safety(states, actions), dtype=np.float64)

    def calibrate(self, states: np.ndarray, actions: np.ndarray | None = None) -> ThriftyGate:
        """Thresholds from training ``states [N, Q]`` (and expert ``actions [N, D]`` for ``δ_r``)."""
        s = _states("states", states)
        mean = np.asarray(self.policy.predict(s)[0])
        self.delta_h = float(np.quantile(self.policy.uncertainty(s), self.novelty_quantile))
        risk = self._risk(s, mean)
        self.beta_h = float(np.quantile(risk, self.risk_quantile))
        self.beta_r = float(np.quantile(risk, self.switch_back_risk_quantile))
        if actions is not None:
            a = np.asarray(actions, dtype=np.float64)
            if a.shape != mean.shape:
                raise ValueError(f"actions must have shape {mean.shape}; got {a.shape}")
            self.delta_r = float(np.mean(np.sum((a - mean) ** 2, axis=1)))
        return self

    def reset(self) -> None:
        """Episode start: robot mode (counters keep accumulating over episodes)."""
        self.expert_mode = False

    def __call__(self, state: np.ndarray, expert_action: np.ndarray | None = None) -> bool:
        if self.delta_h is None:
            raise RuntimeError("ThriftyGate is not calibrated: call calibrate(states, actions)")
        s = _state(state)
        a = np.asarray(self.policy.act(s), dtype=np.float64)
        risk = float(self._risk(s[None, :], a[None, :])[0])
        if not self.expert_mode:
            nov = self.policy.uncertainty_one(s) if hasattr(self.policy, "uncertainty_one") else \
                float(self.policy.uncertainty(s[None, :])[0])
            if nov > self.delta_h:
                self.num_switch_novelty += 1
                self.expert_mode = True
            elif risk > self.beta_h:
                self.num_switch_risk += 1
                self.expert_mode = True
            if not self.expert_mode:
                return False
            self.expert_steps += 1
            return True
        # expert mode: the expert acts now; decide whether the robot takes the next step
        self.expert_steps += 1
        if expert_action is None and self.expert_action_fn is not None:
            expert_action = self.expert_action_fn(s)
        close = True if expert_action is None else \
            float(np.sum((np.asarray(expert_action, dtype=np.float64) - a) ** 2)) < self.delta_r
        if close and risk < self.beta_r:
            self.num_switch_back += 1
            self.expert_mode = False
        return True


class AlwaysExpert:
    """``g(s) = 1``: the expert always acts (BC data collection)."""

    def reset(self) -> None:
        """Memoryless."""

    def __call__(self, state: np.ndarray) -> bool:
        return True


class NeverExpert:
    """``g(s) = 0``: the robot always acts (deployment / test roll-outs)."""

    def reset(self) -> None:
        """Memoryless."""

    def __call__(self, state: np.ndarray) -> bool:
        return False


class HoldGate:
    """A gate that, once it hands control to the expert, keeps it there for at least ``hold`` steps.

    The thesis's gate (3.5) decides per state, so where ``Risk`` hovers about ``χ`` it hands over and back every
    step or two; Table 3.2 counts each auto → expert switch as a burden on the person, who cannot take over for a
    tenth of a second. With a hold, a switch to the expert at step ``t`` keeps expert mode through ``t + hold − 1``
    whatever the wrapped gate says there; the wrapped gate is still asked at every step (its ``last_risk`` stays
    current), and a new expert decision inside the stretch restarts it. ``hold = 1`` is the wrapped gate itself.
    Any other attribute (``chi``, ``calibration``, ``risk_model``) is the wrapped gate's.

    :param gate: a :class:`~bdi_ppl.protocols.Gate`.
    :param hold: the minimum length (steps, an int ≥ 1) of an expert-mode stretch.

    >>> class Flicker:
    ...     def __init__(self): self.t = -1
    ...     def reset(self): self.t = -1
    ...     def __call__(self, s): self.t += 1; return self.t % 4 == 0
    >>> g = HoldGate(Flicker(), hold=3)
    >>> [g(np.zeros(1)) for _ in range(8)]
    [True, True, True, False, True, True, True, False]
    """

    def __init__(self, gate: object, hold: int):
        if not callable(gate):
            raise TypeError(f"gate must be callable (state -> bool); got {type(gate).__name__}")
        if isinstance(hold, bool) or not isinstance(hold, (int, np.integer)) or hold < 1:
            raise ValueError(f"hold must be an int >= 1 (steps); got {hold!r}")
        self.gate, self.hold = gate, int(hold)
        self._left = 0

    def __getattr__(self, name: str) -> object:
        if name in ("gate", "hold", "_left"):
            raise AttributeError(name)
        return getattr(self.gate, name)

    def reset(self) -> None:
        """Resets the wrapped gate and ends any stretch in progress (call at each episode's start)."""
        if callable(getattr(self.gate, "reset", None)):
            self.gate.reset()
        self._left = 0

    def __call__(self, state: np.ndarray) -> bool:
        if bool(self.gate(state)):
            self._left = self.hold
        expert = self._left > 0
        self._left = max(self._left - 1, 0)
        return expert
