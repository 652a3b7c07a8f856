"""The learning loops — on-policy (Algorithms 1/2) and disturbance injection (Algorithms 3/4) — and the
gates ``g(s)`` of the on-policy meta-policy (2.5)."""

from __future__ import annotations

from bdi_ppl.loops.disturbance import DisturbanceLoopConfig, DisturbanceResult, run_disturbance_loop
from bdi_ppl.loops.gates import AlwaysExpert, NeverExpert, OracleGate, RandomGate, ThresholdGate, ThriftyGate
from bdi_ppl.loops.onpolicy import OnPolicyLoopConfig, OnPolicyResult, run_onpolicy_loop

__all__ = ["DisturbanceLoopConfig", "DisturbanceResult", "run_disturbance_loop", "OnPolicyLoopConfig",
           "OnPolicyResult", "run_onpolicy_loop", "AlwaysExpert", "NeverExpert", "OracleGate", "RandomGate",
           "ThresholdGate", "ThriftyGate"]
