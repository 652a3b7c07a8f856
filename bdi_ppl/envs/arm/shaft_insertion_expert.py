"""A risk-sensitive scripted expert for ``ur5e_shaft_insertion`` (the thesis's human demonstrator of 4.5.3, modelled
as in 4.4.1: fast in open space, slow near the hole, signal-dependent motor noise; Table 4.5's instruction "move
the shaft from the starting point to the hole while sequentially decelerating the robotic arm").

It is the shaft-reach expert's controller (:class:`~bdi_ppl.envs.arm.shaft_reach_expert.ShaftReachExpert`) on the
insertion scene's geometry (:mod:`~bdi_ppl.envs.arm.insertion_scene`), with the shaft tip ``x`` in place of the
tcp:

* **Routes**: hole ``j`` = 0, 1, 0, … (``route_choice="alternate"``, the thesis's "inserts the shaft into each
  hole alternatively"), or random, or fixed (``route=j``). Path ``x_0 → A_j → g_j``: to the approach point 4 cm
  above mouth ``M_j``, then straight down into the hole to the goal 3.5 cm below the mouth.
* **Control**: in hole ``j``'s column (the tip's horizontal distance ``e`` to its axis below ``capture_radius``,
  or the tip below ``A_j``'s height) it corrects ``e`` (capped P term) and descends only as fast as it is
  aligned, ``u_z = −min(v·max(0, 1 − ‖e‖/e_tol), k_g (x_z − g_z))`` with ``e_tol`` = 1 mm (the clearance);
  elsewhere ``u = clip_norm(k_g (A_j − x), v)``.
* **Speed**: ``v = v_slow + (v_fast − v_slow)·smoothstep((c − c_slow)/(c_fast − c_slow))`` with ``c`` the tip's
  distance to the nearest hole mouth (0 in a hole; :func:`~bdi_ppl.envs.arm.insertion_scene.mouth_clearance`).
  Defaults ``v_slow / v_fast`` = 0.02 / 0.15 = 0.13, ``c_slow`` = 1 cm, ``c_fast`` = 8 cm.
* **Motor noise** ``ε ~ N(0, (κ‖u‖)² I₃)``, κ = 0.1.
* **HG-DAgger oracle**: take over iff the tip is more than ``max_deviation`` (3 cm) off the path, or within
  ``min_clearance`` (6 mm) of the base's top while more than 1 mm off every hole's axis (about to land on the
  base: the thesis's "physical contact"), now or after repeating the last displacement; hysteresis as the
  shaft-reach oracle.

>>> import numpy as np
>>> from bdi_ppl.envs.arm.shaft_insertion import ShaftInsertionEnv
>>> env = ShaftInsertionEnv(); obs, _ = env.reset(seed=0)
>>> ex = ShaftInsertionExpert(env, np.random.default_rng(0)); ex.reset(obs)
>>> ex.route, ex.act(obs).shape, ex.would_intervene(obs)
(0, (3,), False)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bdi_ppl.envs.arm.insertion_scene import (
    APPROACH_HEIGHT,
    BASE_HEIGHT,
    HOLES,
    START_TIP,
    approach_point,
    goal_point,
    mouth_clearance,
)
from bdi_ppl.envs.arm.shaft_reach_expert import ShaftReachExpert, ShaftReachExpertConfig

__all__ = ["ShaftInsertionExpert", "ShaftInsertionExpertConfig", "make_shaft_insertion_expert"]


@dataclass(frozen=True)
class ShaftInsertionExpertConfig(ShaftReachExpertConfig):
    """Gains and speeds of a :class:`ShaftInsertionExpert` (m, m/s, 1/s); the clearances are the tip's distance to
    the nearest hole mouth."""

    fast_speed: float = 0.15
    slow_speed: float = 0.02
    slow_clearance: float = 0.01
    fast_clearance: float = 0.08
    capture_radius: float = 0.01
    align_tol: float = 0.001  # e_tol (m): the 1 mm clearance
    lateral_max: float = 0.02
    min_clearance: float = 0.006  # would_intervene: height (m) above the base's top counted as "about to land"
    axis_tol: float = 0.001  # would_intervene: horizontal distance (m) to a hole's axis counted as aligned


class ShaftInsertionExpert(ShaftReachExpert):
    """The risk-sensitive shaft-insertion expert (module docstring); implements ``Expert``.

    :param env: a (wrapped) :class:`~bdi_ppl.envs.arm.shaft_insertion.ShaftInsertionEnv`.
    :param rng: the expert's own generator (motor noise, random route choice).
    :param route_choice: ``"alternate"`` or ``"random"``.
    :param route: a fixed hole (0 or 1), or None.
    :param config: a :class:`ShaftInsertionExpertConfig`; ``overrides`` change its fields (``noise_scale=0.0``).
    """

    config_class = ShaftInsertionExpertConfig
    column_z = BASE_HEIGHT + APPROACH_HEIGHT

    def _check_env(self, inner: Any) -> None:
        if not hasattr(inner, "tip_position"):
            raise TypeError(f"env must be a ShaftInsertionEnv; got {type(inner).__name__}")

    def start_point(self, inner: Any) -> np.ndarray:
        return START_TIP.copy()

    def goal(self, j: int) -> np.ndarray:
        return goal_point(j)

    def approach(self, j: int) -> np.ndarray:
        return approach_point(j)

    def clearance(self, x: np.ndarray) -> float:
        return float(mouth_clearance(x))

    def too_close(self, x: np.ndarray, factor: float = 1.0) -> bool:
        low = x[2] - BASE_HEIGHT < factor * self.config.min_clearance
        return bool(low and np.min(np.linalg.norm(x[:2] - HOLES, axis=1)) > self.config.axis_tol)

    def tcp(self, state: np.ndarray) -> np.ndarray:
        """The shaft tip (m) of ``state`` (the point this expert steers)."""
        from bdi_ppl.envs.arm.shaft_insertion import tip_from_state

        s = np.asarray(state, dtype=np.float64)
        if s.ndim != 1:
            raise ValueError(f"state must be a single state [6]; got shape {s.shape}")
        return tip_from_state(s)

    tip = tcp


def make_shaft_insertion_expert(env: Any, rng: np.random.Generator, **kw: Any) -> ShaftInsertionExpert:
    """The registry's expert factory for ``ur5e_shaft_insertion``."""
    return ShaftInsertionExpert(env, rng, **kw)
