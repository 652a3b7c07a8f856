"""Four simulated demonstrators ("subjects") that differ in their risk sensitivity, for every task's expert.

The thesis's robot experiments (Tables 3.1/3.2, section 3.6; Table 4.5, section 4.5.3) report the mean and
standard deviation over **four human subjects** with robotics experience, each trained until they succeeded
consistently (3.6: "until they became achieving success in each scenario consecutively"; Table 4.5: "practiced
velocity control and make a smooth trajectory ... while sequentially decelerating the robotic arm"), and whose
results differ "due to the inherent differences between human-specific strategies" (4.5.3). In the models of
3.4.1 / 4.4.1 a demonstrator differs in two numbers: how much it slows down near a clearance (the slow-down ratio
``v_slow / v_fast``, the speed–accuracy trade-off) and its signal-dependent motor noise ``κ`` (std ``κ‖u‖``).

A :class:`Subject` is therefore two multipliers applied to **whatever task expert** the registry builds:

* ``slow_scale`` multiplies the expert's slow speed (``slow_speed`` for the UR5e and 2-D experts,
  ``slow_factor`` for the metaworld ones) and so its slow/fast ratio (the fast speed is kept);
* ``kappa_scale`` multiplies its motor-noise coefficient ``noise_scale`` (κ).

The four profiles (:data:`SUBJECTS`; measured per task in ``docs/tasks/``, "Simulated subjects"):

=============  ==========  ===========  ===================================================================
name           slow_scale  kappa_scale  who
=============  ==========  ===========  ===================================================================
``subject_a``  0.8         0.5          cautious and steady: slows down most, the least motor noise
``subject_b``  1.0         1.0          the task's calibrated default expert
``subject_c``  1.5         1.0          brisk: slows down least (the highest slow/fast ratio)
``subject_d``  0.9         1.5          shaky: 1.5 × the default motor noise, compensates by slowing down
=============  ==========  ===========  ===================================================================

Every one still succeeds on every UR5e task unperturbed (the thesis's trained subjects); they differ in what the
learners read from them: the speed (DP-OnIL's precision) and the action variance (MHGP-BDI's noise process).

A study picks one per run with the expert option ``subject`` (``[expert] subject = "subject_a"``, or
``sweep.expert.subject = ["subject_a", "subject_b", "subject_c", "subject_d"]``); the registry's
:func:`~bdi_ppl.envs.registry.make_expert` resolves it after the other expert options, so ``[expert]
noise_scale = 0.05`` with ``subject_d`` gives κ = 0.075.

>>> get_subject("subject_d").kappa_scale
1.5
>>> from bdi_ppl.envs.arm.shaft_reach_expert import ShaftReachExpertConfig
>>> subject_overrides("subject_a", ShaftReachExpertConfig())
{'slow_speed': 0.02, 'noise_scale': 0.05}
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

__all__ = ["Subject", "SUBJECTS", "get_subject", "subject_overrides", "SPEED_FIELDS"]

#: the config fields a subject's ``slow_scale`` multiplies, in order of preference (the first the config has)
SPEED_FIELDS = ("slow_speed", "slow_factor")


@dataclass(frozen=True)
class Subject:
    """A simulated demonstrator: multipliers of a task expert's slow speed and of its motor noise κ."""

    name: str
    slow_scale: float  # × the expert's slow speed (slow_speed / slow_factor): its slow/fast ratio
    kappa_scale: float  # × the expert's motor-noise coefficient κ (noise_scale)
    description: str = ""

    def __post_init__(self) -> None:
        for attr in ("slow_scale", "kappa_scale"):
            v = getattr(self, attr)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"{attr} must be a finite number > 0; got {v!r}")


#: the four subjects (module docstring)
SUBJECTS: dict[str, Subject] = {s.name: s for s in (
    Subject("subject_a", 0.8, 0.5, "cautious and steady: slows down most, the least motor noise"),
    Subject("subject_b", 1.0, 1.0, "the task's calibrated default expert"),
    Subject("subject_c", 1.5, 1.0, "brisk: slows down least (the highest slow/fast ratio)"),
    Subject("subject_d", 0.9, 1.5, "shaky: 1.5 × the default motor noise, compensates by slowing down"),
)}


def get_subject(name: Any) -> Subject:
    """The subject called ``name``; an unknown name raises a ``ValueError`` listing the known ones."""
    if not isinstance(name, str) or name not in SUBJECTS:
        raise ValueError(f"subject must be one of {list(SUBJECTS)}; got {name!r}")
    return SUBJECTS[name]


def subject_overrides(name: str, config: Any) -> dict[str, float]:
    """The expert-config fields that make ``config`` (a task expert's config dataclass) subject ``name``: its slow
    speed field (:data:`SPEED_FIELDS`) times ``slow_scale`` and ``noise_scale`` times ``kappa_scale``.

    Raises a ``ValueError`` if the config has no slow-speed field or no ``noise_scale``, or if the scaled slow
    speed would exceed the fast one (``fast_speed``; 1 for ``slow_factor``)."""
    subject = get_subject(name)
    names = {f.name for f in fields(config)}
    speed = next((f for f in SPEED_FIELDS if f in names), None)
    if speed is None or "noise_scale" not in names:
        raise ValueError(f"config {type(config).__name__} has no slow-speed field {SPEED_FIELDS} or no "
                         f"noise_scale: subjects do not apply to its expert")
    slow = round(float(getattr(config, speed)) * subject.slow_scale, 12)
    fast = float(getattr(config, "fast_speed", 1.0))
    if slow > fast:
        raise ValueError(f"subject {name!r}: {speed} {getattr(config, speed)} × {subject.slow_scale} = {slow} "
                         f"exceeds the fast speed {fast}")
    return {speed: slow, "noise_scale": round(float(config.noise_scale) * subject.kappa_scale, 12)}
