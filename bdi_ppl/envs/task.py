"""The 2-D clearance-limited task as a Gymnasium environment (sections 3.5.1 and 4.4.1).

State (observation) ``s = (x, y)``: the agent centre in cm (float64); with ``layout.observe_velocity``
``s = (x, y, v_x, v_y)``, the position and the velocity (cm/step). Action ``u = (u_x, u_y)``: the
velocity command in cm/step, clipped to ``[−max_action, max_action]``. Dynamics, with first-order
inertia ``α`` (``layout.inertia_alpha``; α = 1 means the command is executed exactly):

.. math::
    v_{t+1} = v_t + α (u_t − v_t), \\qquad p_{t+1} = p_t + v_{t+1}.

Unless ``observe_velocity`` is set the velocity ``v`` is hidden simulator state, as in the thesis where
the state is the position (with α = 1, ``v`` is the last command and the position is the whole state).
A layout may add the robot's execution error: ``u`` is executed as ``u + ε``,
``ε ~ N(0, (σ0 + κ‖u‖)² I)`` (``execution_noise_std`` σ0, ``execution_noise_scale`` κ; default 0), drawn
from the env's generator, so an episode is reproducible from its reset seed. Each step is swept exactly
against the walls (``Layout.sweep``); the episode ends on

* ``"collision"`` — any wall contact (touching counts); the agent stops at the contact point;
* ``"out_of_bounds"`` — the footprint leaves ``layout.bounds``; the agent stops on the boundary;
* ``"success"`` — the centre ends a step within ``goal_radius`` of ``goal``;
* ``"timeout"`` — ``max_steps`` steps without any of the above (``truncated``).

The first three set ``terminated``. ``info["termination"]`` is one of those strings or None while
running, and ``info["is_success"]`` a bool. Reward: +1 on success, −1 on collision/out-of-bounds,
else 0.

>>> env = ClearanceTaskEnv("aperture")
>>> obs, info = env.reset(seed=0, options={"noise": "none"})
>>> obs.tolist(), info["termination"]
([5.0, 19.5], None)
>>> obs, r, terminated, truncated, info = env.step([1.0, 0.0])
>>> obs.tolist(), terminated
([6.0, 19.5], False)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from bdi_ppl.envs.geometry import exit_time
from bdi_ppl.envs.layouts import Layout, get_layout

__all__ = ["ClearanceTaskEnv", "NOISE_MODES", "TERMINATIONS"]

NOISE_MODES = ("train", "test", "none")
TERMINATIONS = ("success", "collision", "out_of_bounds", "timeout")


class ClearanceTaskEnv(gym.Env):
    """A clearance-limited 2-D task (see the module docstring).

    :param layout: a task name (``"aperture"``, ``"wall_wide"``, ``"wall_complex"``) or a
        :class:`~bdi_ppl.envs.layouts.Layout`.
    :param overrides: layout fields to change, e.g. ``max_steps=100`` or ``inertia_alpha=0.3``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 40}

    def __init__(self, layout: str | Layout = "aperture", render_mode: str | None = None,
                 **overrides: Any) -> None:
        self.layout: Layout = get_layout(layout, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}; "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        b = self.layout.bounds
        m = self.layout.max_action
        low, high = [b.xmin, b.ymin], [b.xmax, b.ymax]
        if self.layout.observe_velocity:  # |v_i| ≤ max_action: v is a convex mix of clipped commands
            low, high = low + [-m, -m], high + [m, m]
        self.observation_space = spaces.Box(low=np.array(low), high=np.array(high), dtype=np.float64)
        self.action_space = spaces.Box(low=-m, high=m, shape=(2,), dtype=np.float64)
        self._pos = np.array(self.layout.start, dtype=np.float64)
        self._vel = np.zeros(2)
        self._steps = 0
        self._termination: str | None = None
        self._trace: list[np.ndarray] = []

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode. ``options["noise"]`` ∈ {"train", "test", "none"} (default "train")
        picks the half-width of the uniform start perturbation (``layout.train_noise`` /
        ``test_noise`` / 0, cm per coordinate); ``options["start"]`` overrides the nominal start."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"noise", "start"})
        if unknown:
            raise ValueError(f"options has unknown key(s) {unknown}; known: ['noise', 'start']")
        noise = options.get("noise", "train")
        if noise not in NOISE_MODES:
            raise ValueError(f"options['noise'] must be one of {NOISE_MODES}; got {noise!r}")
        half = {"train": self.layout.train_noise, "test": self.layout.test_noise, "none": 0.0}[noise]
        start = np.asarray(options.get("start", self.layout.start), dtype=np.float64)
        if start.shape != (2,) or not np.all(np.isfinite(start)):
            raise ValueError(f"options['start'] must be a finite (x, y); got {start!r}")
        pos = start + self.np_random.uniform(-half, half, size=2) if half > 0 else start.copy()
        if not self.layout.center_bounds.contains(pos) or self.layout.in_contact(pos):
            raise ValueError(f"start position {pos.tolist()} is in contact with a wall or out of bounds")
        self._pos, self._vel, self._steps, self._termination = pos, np.zeros(2), 0, None
        self._trace = [pos.copy()]
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._termination is not None:
            raise RuntimeError(f"episode already ended ({self._termination}); call reset()")
        u = np.asarray(action, dtype=np.float64)
        if u.shape != (2,):
            raise ValueError(f"action must have shape (2,); got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError(f"action must be finite; got {u.tolist()}")
        m = self.layout.max_action
        u = np.clip(u, -m, m)
        lay = self.layout
        executed = u
        if lay.execution_noise_std > 0 or lay.execution_noise_scale > 0:
            std = lay.execution_noise_std + lay.execution_noise_scale * float(np.hypot(*u))
            executed = np.clip(u + std * self.np_random.standard_normal(2), -m, m)
        self._vel = self._vel + lay.inertia_alpha * (executed - self._vel)
        p, d = self._pos, self._vel
        t_wall = lay.sweep(p, d)
        t_out = exit_time(p, d, lay.center_bounds)
        reward, terminated = 0.0, False
        if t_wall is not None and (t_out is None or t_wall <= t_out):
            self._pos = p + t_wall * d
            self._termination, reward, terminated = "collision", -1.0, True
        elif t_out is not None:
            self._pos = np.clip(p + t_out * d, *self._center_limits())
            self._termination, reward, terminated = "out_of_bounds", -1.0, True
        else:
            self._pos = p + d
            if float(np.hypot(*(self._pos - lay.goal))) <= lay.goal_radius:
                self._termination, reward, terminated = "success", 1.0, True
        self._steps += 1
        truncated = False
        if self._termination is None and self._steps >= lay.max_steps:
            self._termination, truncated = "timeout", True
        self._trace.append(self._pos.copy())
        info = self._info()
        info["applied_action"] = u
        info["executed_action"] = executed
        return self._obs(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the layout and this episode's path so far as an ``[H, W, 3]`` uint8 image."""
        if self.render_mode is None:
            return None
        from bdi_ppl.envs.render import figure_to_rgb, plot_layout, plot_path

        fig, ax = plot_layout(self.layout)
        plot_path(ax, np.array(self._trace), color="tab:blue")
        return figure_to_rgb(fig)

    # ------------------------------------------------------------------ replay (robomimic style)
    def get_state(self) -> dict[str, Any]:
        """The full simulator state: ``position`` [2] cm, hidden ``velocity`` [2] cm/step, ``step``
        count and ``termination``. Restore it exactly with :meth:`reset_to`."""
        return {"position": self._pos.copy(), "velocity": self._vel.copy(), "step": int(self._steps),
                "termination": self._termination}

    def reset_to(self, state: dict[str, Any]) -> np.ndarray:
        """Restore a state from :meth:`get_state`; returns the observation."""
        if not isinstance(state, dict):
            raise TypeError(f"state must be a dict from get_state(); got {type(state).__name__}")
        missing = sorted({"position", "velocity", "step"} - set(state))
        if missing:
            raise ValueError(f"state is missing key(s) {missing}")
        pos = np.array(state["position"], dtype=np.float64)
        vel = np.array(state["velocity"], dtype=np.float64)
        if pos.shape != (2,) or vel.shape != (2,) or not np.all(np.isfinite(np.r_[pos, vel])):
            raise ValueError("state['position'] and state['velocity'] must be finite arrays of shape (2,)")
        term = state.get("termination")
        if term is not None and term not in TERMINATIONS:
            raise ValueError(f"state['termination'] must be None or one of {TERMINATIONS}; got {term!r}")
        self._pos, self._vel, self._steps, self._termination = pos, vel, int(state["step"]), term
        self._trace = [pos.copy()]
        return self._obs()

    # ------------------------------------------------------------------ helpers
    def _obs(self) -> np.ndarray:
        return np.r_[self._pos, self._vel] if self.layout.observe_velocity else self._pos.copy()

    @property
    def position(self) -> np.ndarray:
        return self._pos.copy()

    @property
    def velocity(self) -> np.ndarray:
        """The hidden executed velocity (cm/step)."""
        return self._vel.copy()

    def _center_limits(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.layout.center_bounds
        return np.array([c.xmin, c.ymin]), np.array([c.xmax, c.ymax])

    def _info(self) -> dict[str, Any]:
        return {"termination": self._termination, "is_success": self._termination == "success",
                "step": self._steps}
