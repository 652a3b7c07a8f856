"""The task's velocity mapping: which input channel drives which action coordinate, and at what scale.

A task's action is a vector of velocities (and, for the UR5e ring threading in simulation, a gripper
command). :func:`velocity_mapping` reads it off the task env — a 2-D task's ``layout.max_action``, a UR5e
task's ``translation_axes`` / ``rot_axes`` / gripper and its action space — so
:class:`~bdi_ppl.teleop.human.HumanExpert` and :class:`~bdi_ppl.teleop.inputs.PygameInput` never assume a
dimension. One channel per action coordinate, in the action's order:

=========  ==========================  =================================  ==============================
channel    meaning                     keyboard (+ / −)                   gamepad (SDL joystick, Xbox)
=========  ==========================  =================================  ==============================
``x``      world x velocity            Right / Left                       left stick, axis 0
``y``      world y velocity            Up / Down                          left stick, axis 1 (inverted)
``z``      world z velocity            W or PageUp / S or PageDown        right stick vertical, axis 4
                                                                          (inverted)
``rx``…    angular rate about the      ``rx``: I / K, ``ry``: L / J,      1st rotation: right stick
``rz``     world x / y / z axis        ``rz``: E / Q                      horizontal (axis 3); 2nd: D-pad
                                                                          left/right; 3rd: D-pad up/down
``grip``   gripper (−1 open … +1       C closes, O opens (latched: the    RB (button 5) closes, LB
           closed)                     command stays until changed)       (button 4) opens (latched)
=========  ==========================  =================================  ==============================

A channel's value is in [−1, 1]; the action is ``value · scale`` (the action space's bound: cm/step for a
2-D task, m/s and rad/s for a UR5e task, 1 for the gripper). Shift (keyboard) slows every velocity channel
to ×0.25; the gamepad's sticks are proportional. The gripper is latched because it is a position command
(the finger target follows ``g``): a released key must not half-open the hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["VelocityMapping", "velocity_mapping", "CHANNELS", "ROTATION_CHANNELS"]

CHANNELS = ("x", "y", "z", "rx", "ry", "rz", "grip")
ROTATION_CHANNELS = ("rx", "ry", "rz")


@dataclass(frozen=True)
class VelocityMapping:
    """One input channel per action coordinate (module docstring).

    :param channels: the channel of each action coordinate, from :data:`CHANNELS`, each at most once.
    :param scale: per coordinate, the action at full deflection (> 0; the action space's bound).
    :param units: the velocity unit shown to the person (``"cm/step"``, ``"m/s"``).
    :param task: the task's registry name, for messages and recordings.
    :param plane: a 2-D task's plane (cm), on which the mouse can lead the agent (leader-following).
    """

    channels: tuple[str, ...]
    scale: tuple[float, ...]
    units: str = "cm/step"
    task: str | None = None
    plane: bool = False

    def __post_init__(self) -> None:
        ch = tuple(self.channels)
        if not ch or len(set(ch)) != len(ch) or any(c not in CHANNELS for c in ch):
            raise ValueError(f"channels must be distinct names from {CHANNELS}; got {self.channels!r}")
        sc = np.asarray(self.scale, dtype=np.float64)
        if sc.shape != (len(ch),) or not np.all(np.isfinite(sc)) or np.any(sc <= 0):
            raise ValueError(f"scale must hold one finite number > 0 per channel ({len(ch)}); got {self.scale!r}")
        object.__setattr__(self, "channels", ch)
        object.__setattr__(self, "scale", tuple(float(v) for v in sc))

    @property
    def dim(self) -> int:
        """The action dimension."""
        return len(self.channels)

    @property
    def planar(self) -> bool:
        """A 2-D task's mapping (x, y on its plane): the only one mouse leader-following applies to (the
        UR5e table sweep's x, y velocity is not: its window shows no plane under the mouse)."""
        return self.plane and self.channels == ("x", "y")

    @property
    def translation(self) -> tuple[int, ...]:
        """Indices of the translation coordinates (x, y, z) within the action."""
        return tuple(i for i, c in enumerate(self.channels) if c in ("x", "y", "z"))

    @classmethod
    def planar_task(cls, max_action: float, task: str | None = None) -> VelocityMapping:
        """A 2-D task's mapping: x, y at ``max_action`` cm/step."""
        return cls(("x", "y"), (max_action, max_action), "cm/step", task, plane=True)

    def action(self, command: np.ndarray) -> np.ndarray:
        """``clip(command, ±1) · scale``: the action of channel values ``command`` ``[dim]``."""
        c = np.asarray(command, dtype=np.float64)
        if c.shape != (self.dim,) or not np.all(np.isfinite(c)):
            raise ValueError(f"command must be a finite array of shape ({self.dim},); got shape {c.shape}")
        return np.clip(c, -1.0, 1.0) * np.asarray(self.scale)

    def command(self, action: np.ndarray) -> np.ndarray:
        """The inverse: the channel values ``clip(action / scale, ±1)`` that make ``action``."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (self.dim,):
            raise ValueError(f"action must have shape ({self.dim},); got {a.shape}")
        return np.clip(a / np.asarray(self.scale), -1.0, 1.0)


def velocity_mapping(env: Any) -> VelocityMapping:
    """The mapping of a (wrapped) task env: a 2-D task's (x, y) at ``layout.max_action``, or a UR5e task's
    translation axes, rotation axes and gripper at its action space's bounds."""
    from bdi_ppl.envs.registry import task_name_of

    inner = getattr(env, "unwrapped", env)
    task = task_name_of(env)
    layout = getattr(inner, "layout", None)
    if layout is not None and hasattr(layout, "max_action"):
        return VelocityMapping.planar_task(layout.max_action, task)
    if not hasattr(inner, "translation_axes"):
        raise TypeError(f"env must be a 2-D task or a UR5e task (an ArmEnv); got {type(inner).__name__}")
    channels = [("x", "y", "z")[a] for a in inner.translation_axes] + [ROTATION_CHANNELS[a] for a in inner.rot_axes]
    if inner.has_gripper:
        channels.append("grip")
    high = np.asarray(inner.action_space.high, dtype=np.float64)
    if high.shape != (len(channels),):
        raise ValueError(f"env's action space {inner.action_space} does not match its axes {channels}")
    return VelocityMapping(tuple(channels), tuple(high), "m/s", task)
