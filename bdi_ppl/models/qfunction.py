"""ThriftyDAgger's risk critic ``Q^π(s, a)`` (Hoque et al. 2021; thesis Table A.5).

``Q(s, a) ∈ (0, 1)`` is the discounted probability that the task *succeeds* when the robot policy
``π`` continues from ``(s, a)``: reward ``r = 1`` on the transition that reaches success, episodes end
on success, failure or time-out, and

.. math::  Q(s_t, a_t) \\leftarrow r_t + \\gamma (1 - d_t) \\min_{j=1,2} \\bar Q_j(s_{t+1}, \\pi(s_{t+1}))

(TD with twin heads, Polyak-averaged target networks and a sigmoid output, as in ThriftyDAgger's
code; Table A.5: minibatch 50, ``γ = 0.9999``). ``target="mc"`` regresses on the Monte-Carlo return
``γ^{T−t} · 1[success]`` instead (fast and exact for on-policy data). ``safety(s, a) = min_j Q_j``;
the ThriftyDAgger risk is ``1 − safety``. It is trained on the robot's own on-policy episodes, failed
and successful (the loop must hand it *all* transitions, auto and expert mode).

This is a regression on bootstrapped targets, not a likelihood, so it is trained by plain
``torch.optim.Adam`` on the TD loss; the network is still a
:class:`~bdi_ppl.models.nets.BatchedMLP` PyroModule. Inputs ``[s, a]`` are standardised inside.

>>> import numpy as np
>>> s = np.linspace(0, 1, 20)[:, None]; a = np.zeros((20, 1))
>>> done = np.zeros(20, bool); done[[9, 19]] = True
>>> succ = np.zeros(20, bool); succ[9] = True           # episode 1 succeeds, episode 2 fails
>>> q = QFunction(num_steps=200, target="mc", seed=0).fit(s, a, s, succ, done)
>>> q.safety(s[:2], a[:2]).shape
(2,)
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence

import numpy as np
import torch

from bdi_ppl.checks import check_choice, check_int, check_number, check_sizes
from bdi_ppl.models.nets import (
    BatchedMLP,
    FitReport,
    NeuralModel,
    Scaler,
    activation_name,
    as_float_array,
    local_params,
    single_thread,
    snapshot,
    std_floor,
)
from bdi_ppl.models.nets import numpy_mlp as _numpy_mlp

__all__ = ["QFunction"]


class QFunction(NeuralModel):
    """Twin-head success-probability critic for :class:`~bdi_ppl.loops.gates.ThriftyGate`.

    :param hidden: hidden sizes (Table A.5: ``(64, 64)``).
    :param activation: ``"hardswish"`` (Table A.5).
    :param lr: Adam learning rate (ThriftyDAgger uses the policy's, 1e-3).
    :param weight_decay: Adam weight decay.
    :param batch_size: minibatch (Table A.5: 50).
    :param gamma: discount (Table A.5: 0.9999).
    :param num_steps: gradient steps per fit.
    :param polyak: target-network averaging ``θ̄ ← ρ θ̄ + (1 − ρ) θ``.
    :param pos_fraction: fraction of each minibatch drawn from success transitions (ThriftyDAgger: 0.1).
    :param target: ``"td"`` (ThriftyDAgger) or ``"mc"`` (Monte-Carlo returns).
    :param seed: seed of the model's ``torch.Generator``.
    :param input_std_floor: a floor (state units) on the standardisation scale of each varying state column
        (:class:`~bdi_ppl.models.scaling.Scaler`; the policy's ``input_std_floor``); 0: plain standardisation.
    """

    def __init__(
        self,
        hidden: Sequence[int] = (64, 64),
        activation: str = "hardswish",
        lr: float = 1e-3,
        weight_decay: float = 0.0,
        batch_size: int = 50,
        gamma: float = 0.9999,
        num_steps: int = 2000,
        polyak: float = 0.995,
        pos_fraction: float = 0.1,
        target: str = "td",
        seed: int = 0,
        input_std_floor: float = 0.0,
    ):
        super().__init__(seed)
        self.input_std_floor = std_floor(input_std_floor)
        self.target = check_choice("target", target, ("td", "mc"))
        self.gamma = check_number("gamma", gamma, low=0.0, high=1.0, low_open=True)
        self.polyak = check_number("polyak", polyak, low=0.0, high=1.0, high_open=True)
        self.pos_fraction = check_number("pos_fraction", pos_fraction, low=0.0, high=1.0)
        self.lr = check_number("lr", lr, low=0.0, low_open=True)
        self.weight_decay = check_number("weight_decay", weight_decay, low=0.0)
        self.batch_size, self.num_steps = check_int("batch_size", batch_size), check_int("num_steps", num_steps)
        self.hidden, self.activation = check_sizes("hidden", hidden), activation_name(activation)
        self.in_scaler: Scaler | None = None
        self.state_dim: int | None = None
        self.action_dim: int | None = None

    def _q(self, net_forward, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(net_forward(x)[..., 0])  # [2, B]

    def fit(
        self,
        states: np.ndarray,
        actions: np.ndarray,
        next_states: np.ndarray,
        success: np.ndarray,
        done: np.ndarray,
        policy: object | None = None,
    ) -> QFunction:
        """Fit on transitions ``(s_n, a_n, s'_n)`` in episode order.

        :param success: ``[N]`` bool, True on the transition that reached task success (``r_n = 1``).
        :param done: ``[N]`` bool, True on every episode's last transition (success, failure, time-out).
        :param policy: the robot policy ``π`` (``predict``) for the TD target ``Q(s', π(s'))``;
            required for ``target="td"``.
        """
        s = as_float_array("states", states, 2, self.state_dim)
        a = as_float_array("actions", actions, 2, self.action_dim)
        s2 = as_float_array("next_states", next_states, 2, s.shape[1])
        n = s.shape[0]
        r = np.asarray(success, dtype=bool).astype(np.float64)
        d = np.asarray(done, dtype=bool).astype(np.float64)
        for name, arr in (("actions", a), ("next_states", s2), ("success", r), ("done", d)):
            if arr.shape[0] != n:
                raise ValueError(f"{name} has {arr.shape[0]} rows but states has {n}")
        if np.any((r > 0) & (d == 0)):
            raise ValueError("success transitions must also be done (episodes end on success)")
        if self.target == "td" and policy is None:
            raise ValueError("policy is required for target='td' (the TD target needs π(s'))")
        t0 = time.perf_counter()
        with local_params(), single_thread():
            if not hasattr(self, "net"):
                self.state_dim, self.action_dim = s.shape[1], a.shape[1]
                self.net = BatchedMLP(2, s.shape[1] + a.shape[1], 1, self.hidden, self.activation,
                                      self._generator())
            g = self._generator(1)
            self._reinit(self.net, g)
            # the floor on the state's columns only (the policy's and the precision net's inputs)
            floor = np.r_[np.full(s.shape[1], self.input_std_floor), np.zeros(a.shape[1])]
            sa = np.concatenate([s, a], axis=1)
            self.in_scaler = Scaler.fit(sa, floor)
            f32 = lambda z: torch.as_tensor(z, dtype=torch.float32)  # noqa: E731
            x = f32(self.in_scaler.transform(sa))
            rt, dt = f32(r), f32(d)
            if self.target == "td":
                a2 = np.asarray(policy.predict(s2)[0], dtype=np.float64)
                x2 = f32(self.in_scaler.transform(np.concatenate([s2, a2], axis=1)))
                targ = copy.deepcopy(self.net)
                for p in targ.parameters():
                    p.requires_grad_(False)
            else:
                ret, nxt = np.zeros(n), 0.0
                for i in range(n - 1, -1, -1):
                    nxt = r[i] + self.gamma * (1.0 - d[i]) * nxt
                    ret[i] = nxt
                mc = f32(ret)
            pos = torch.nonzero(rt > 0).flatten()
            n_pos = int(round(self.pos_fraction * self.batch_size)) if len(pos) else 0
            opt = torch.optim.Adam(self.net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
            losses = []
            for _step in range(self.num_steps):
                idx = torch.randint(0, n, (self.batch_size - n_pos,), generator=g)
                if n_pos:
                    idx = torch.cat([idx, pos[torch.randint(0, len(pos), (n_pos,), generator=g)]])
                q = self._q(self.net.raw_forward, x[idx])
                if self.target == "td":
                    with torch.no_grad():
                        q2 = self._q(targ.raw_forward, x2[idx]).min(dim=0).values
                        y = rt[idx] + self.gamma * (1 - dt[idx]) * q2
                else:
                    y = mc[idx]
                loss = ((q - y) ** 2).mean(dim=1).sum()
                opt.zero_grad()
                loss.backward()
                opt.step()
                losses.append(loss.item())
                if self.target == "td":
                    with torch.no_grad():
                        for p, pt in zip(self.net.parameters(), targ.parameters(), strict=True):
                            pt.mul_(self.polyak).add_(p, alpha=1 - self.polyak)
            self._weights = snapshot(self.net, self._guide)
        tail = losses[-max(1, len(losses) // 10):]
        self.fit_report = FitReport(epochs=self.num_steps, loss=float(np.mean(tail)),
                                    seconds=time.perf_counter() - t0, losses=losses)
        return self

    def fit_demos(self, demos: object, policy: object | None = None) -> QFunction:
        """Fit on a :class:`~bdi_ppl.data.Demonstrations` holding whole episodes (all modes, in time
        order): an episode's last transition is terminal, and rewarded if the episode succeeded."""
        ep = np.asarray(demos.episode)
        done = np.r_[ep[1:] != ep[:-1], True]
        success = done & np.asarray(demos.success)[ep]
        return self.fit(demos.states, demos.executed_actions, demos.next_states, success, done, policy)

    def safety(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``min_j Q_j(s, a)`` ``[N]`` in ``(0, 1)``: the discounted success probability."""
        self._check_fitted()
        s = as_float_array("states", states, 2, self.state_dim)
        a = as_float_array("actions", actions, 2, self.action_dim)
        if a.shape[0] != s.shape[0]:
            raise ValueError(f"actions has {a.shape[0]} rows but states has {s.shape[0]}")
        z = self.in_scaler.transform(np.concatenate([s, a], axis=1))
        out = _numpy_mlp(self._weights, self.net.activation, z)[..., 0]
        return (1.0 / (1.0 + np.exp(-out))).min(axis=0)

    def risk(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """ThriftyDAgger's risk ``1 − safety(s, a)`` ``[N]``."""
        return 1.0 - self.safety(states, actions)
