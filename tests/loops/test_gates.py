"""Gates: a shared contract (DESIGN example 6) plus arithmetic on hand-made risk models."""

from __future__ import annotations

import numpy as np
import pytest

from bdi_ppl.loops.gates import (
    AlwaysExpert,
    HoldGate,
    NeverExpert,
    OracleGate,
    RandomGate,
    ThresholdGate,
    ThriftyGate,
)
from bdi_ppl.protocols import Gate

STATES = np.linspace(0.0, 1.0, 11)[:, None]


class FirstCoordRisk:
    def risk(self, s):
        return np.asarray(s)[:, 0]


class HandExpert:
    def would_intervene(self, state):
        return bool(state[0] > 0.5)


class HandPolicy:
    """act = 0; uncertainty = |x| (novel far from 0)."""

    def act(self, s):
        return np.zeros(1)

    def predict(self, s):
        return np.zeros((len(s), 1)), np.abs(s[:, :1])

    def uncertainty(self, s):
        return np.abs(s[:, 0])


class HandQ:
    """safety = 1 − y (second coordinate): risky where y is large."""

    def safety(self, s, a):
        return 1.0 - np.asarray(s)[:, 1]


class GateContract:
    """Every gate: is a Gate, returns a Python bool for a [Q] state, reset() works, and is
    reproducible (same construction ⇒ same decisions)."""

    def make(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def states(self):
        return STATES

    def decisions(self, gate):
        gate.reset()
        return [gate(s) for s in self.states()]

    def test_is_gate(self):
        assert isinstance(self.make(), Gate)

    def test_returns_python_bools(self):
        assert all(type(d) is bool for d in self.decisions(self.make()))

    def test_reproducible(self):
        assert self.decisions(self.make()) == self.decisions(self.make())

    def test_rejects_batched_state(self):
        gate = self.make()
        gate.reset()
        if isinstance(gate, (AlwaysExpert, NeverExpert, RandomGate)):
            pytest.skip("state-independent gate")
        with pytest.raises(ValueError, match="state"):
            gate(self.states()[:2])


class TestThresholdGate(GateContract):
    def make(self):
        return ThresholdGate(FirstCoordRisk()).calibrate(STATES)

    def test_chi_is_the_80th_percentile_of_training_risk(self):
        gate = self.make()
        assert gate.chi == pytest.approx(0.8)  # np.quantile(0, .1, ..., 1; 0.8)
        assert self.decisions(gate) == [False] * 9 + [True, True]  # strictly greater than χ

    def test_fixed_chi_is_not_recalibrated(self):
        gate = ThresholdGate(FirstCoordRisk(), chi=0.35).calibrate(STATES)
        assert gate.chi == 0.35
        assert sum(self.decisions(gate)) == 7

    def test_calibration_records_where_chi_lies_among_the_training_risks(self):
        """A fixed χ maps to a share of the training states (in the risk's own units)."""
        fixed = ThresholdGate(FirstCoordRisk(), chi=0.35).calibrate(STATES).calibration
        assert fixed["chi"] == 0.35 and fixed["share_above"] == pytest.approx(7 / 11)
        assert fixed["risk_q50"] == pytest.approx(0.5) and fixed["risk_q95"] == pytest.approx(0.95)
        auto = self.make().calibration
        assert auto["chi"] == pytest.approx(auto["risk_q80"]) and auto["share_above"] == pytest.approx(2 / 11)

    def test_quantile_argument_and_uncalibrated_use(self):
        gate = ThresholdGate(FirstCoordRisk(), quantile=0.5).calibrate(np.array([[1.0], [2.0], [10.0], [3.0]]))
        assert gate.chi == pytest.approx(2.5)
        with pytest.raises(RuntimeError, match="calibrate"):
            ThresholdGate(FirstCoordRisk())(np.zeros(1))
        with pytest.raises(ValueError, match="quantile"):
            ThresholdGate(FirstCoordRisk(), quantile=80)
        with pytest.raises(TypeError, match="risk_model"):
            ThresholdGate(object())


class TestRandomGate(GateContract):
    def make(self):
        return RandomGate(0.7, 2, rng=np.random.default_rng(0))

    @pytest.mark.parametrize("delta0, k", [(0.7, 1), (0.7, 3), (0.5, 2), (1.0, 5), (0.3, 0)])
    def test_expert_rate_is_delta0_to_the_k(self, delta0, k):
        gate = RandomGate(delta0, k, rng=1)
        rate = np.mean([gate(np.zeros(2)) for _ in range(20000)])
        # binomial standard error ≤ 0.0036 at n = 20000; tolerance 0.015 ≈ 4 s.e.
        assert rate == pytest.approx(delta0**k, abs=0.015)
        assert gate.delta == pytest.approx(delta0**k)

    def test_bad_arguments(self):
        with pytest.raises(ValueError, match="delta0"):
            RandomGate(1.5, 1)
        with pytest.raises(ValueError, match="iteration"):
            RandomGate(0.5, -1)


class TestOracleGate(GateContract):
    def make(self):
        return OracleGate(HandExpert())

    def test_follows_the_expert(self):
        assert self.decisions(self.make()) == [bool(x > 0.5) for x in STATES[:, 0]]


class TestAlwaysExpert(GateContract):
    def make(self):
        return AlwaysExpert()

    def test_always(self):
        assert all(self.decisions(self.make()))


class TestNeverExpert(GateContract):
    def make(self):
        return NeverExpert()

    def test_never(self):
        assert not any(self.decisions(self.make()))


TRAIN = np.stack([np.linspace(-1, 1, 21), np.linspace(0, 1, 21)], axis=1)


class TestThriftyGate(GateContract):
    def make(self):
        return ThriftyGate(HandPolicy(), HandQ()).calibrate(TRAIN, np.zeros((21, 1)) + 0.1)

    def states(self):
        return TRAIN

    def test_thresholds(self):
        g = self.make()
        assert g.delta_h == pytest.approx(np.quantile(np.abs(TRAIN[:, 0]), 0.8))
        assert g.beta_h == pytest.approx(np.quantile(TRAIN[:, 1], 0.8))
        assert g.beta_r == pytest.approx(0.5)
        assert g.delta_r == pytest.approx(0.01)  # mean ‖a* − π(s)‖² = 0.1²

    def test_switching_bookkeeping(self):
        g = self.make()  # δ_h = 0.8, β_h = 0.8, β_r = 0.5, δ_r = 0.01
        g.reset()
        assert g(np.array([0.0, 0.1])) is False                 # familiar and safe
        assert g(np.array([0.95, 0.1])) is True                 # novel ⇒ expert (this step)
        assert (g.num_switch_novelty, g.num_switch_risk, g.expert_steps) == (1, 0, 1)
        assert g(np.array([0.0, 0.6]), expert_action=np.zeros(1)) is True  # risk 0.6 ≥ β_r: stay
        assert g.expert_mode and g.num_switch_back == 0
        assert g(np.array([0.0, 0.2]), expert_action=np.ones(1)) is True   # far from π: stay
        assert g.expert_mode
        assert g(np.array([0.0, 0.2]), expert_action=np.zeros(1)) is True  # close and safe: back
        assert not g.expert_mode and g.num_switch_back == 1
        assert g(np.array([0.0, 0.2])) is False
        assert g(np.array([0.0, 0.9])) is True                  # risky (1 − Q = 0.9 > β_h)
        assert (g.num_switch_novelty, g.num_switch_risk, g.expert_steps) == (1, 1, 5)
        g.reset()
        assert not g.expert_mode and g.num_switch_risk == 1      # counters persist over episodes

    def test_expert_action_fn_and_risk_only_switch_back(self):
        g = ThriftyGate(HandPolicy(), HandQ(), expert_action_fn=lambda s: np.ones(1)).calibrate(
            TRAIN, np.zeros((21, 1)))
        g.reset()
        assert g(np.array([0.0, 0.9]))
        assert g(np.array([0.0, 0.1])) and g.expert_mode          # expert far from π: stays
        g2 = ThriftyGate(HandPolicy(), HandQ()).calibrate(TRAIN)   # no δ_r: risk rule alone
        g2.reset()
        assert g2(np.array([0.0, 0.9]))
        assert g2(np.array([0.0, 0.1])) and not g2.expert_mode

    def test_uncalibrated_and_bad_arguments(self):
        with pytest.raises(RuntimeError, match="calibrate"):
            ThriftyGate(HandPolicy(), HandQ())(np.zeros(2))
        with pytest.raises(TypeError, match="qfunction"):
            ThriftyGate(HandPolicy(), object())
        with pytest.raises(ValueError, match="novelty_quantile"):
            ThriftyGate(HandPolicy(), HandQ(), novelty_quantile=2)


class TestHoldGate(GateContract):
    """A minimum expert stretch over a threshold gate that flickers: risk above χ on every third state."""

    def make(self):
        return HoldGate(ThresholdGate(FirstCoordRisk(), chi=0.5), hold=3)

    def states(self):
        return np.array([[1.0] if t % 3 == 0 else [0.0] for t in range(10)])

    def test_every_hand_over_lasts_at_least_hold_steps(self):
        inner = ThresholdGate(FirstCoordRisk(), chi=0.5)
        raw = [inner(s) for s in self.states()]
        assert raw == [True, False, False] * 3 + [True]
        assert self.decisions(HoldGate(inner, hold=2)) == [True, True, False] * 3 + [True]
        assert self.decisions(self.make()) == [True] * 10  # a new hand-over inside the stretch restarts it
        assert self.decisions(HoldGate(inner, hold=1)) == raw  # hold 1 is the wrapped gate

    def test_reset_ends_a_stretch_and_attributes_are_the_wrapped_gates(self):
        gate = HoldGate(ThresholdGate(FirstCoordRisk()).calibrate(STATES), hold=5)
        gate.reset()
        assert gate(np.array([1.0])) and gate(np.array([0.0]))
        gate.reset()
        assert not gate(np.array([0.0]))
        assert gate.chi == pytest.approx(0.8) and gate.calibration["chi"] == pytest.approx(0.8)
        assert gate.last_risk == 0.0

    def test_bad_arguments(self):
        for bad in (0, -1, 2.0, True):
            with pytest.raises(ValueError, match="hold"):
                HoldGate(AlwaysExpert(), bad)
        with pytest.raises(TypeError, match="gate"):
            HoldGate(object(), 2)
