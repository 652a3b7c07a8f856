"""Diagnosis only (issue 14): run ``bdi-ppl`` in-process with the ``ur5e_shaft_reach`` scene's slot narrowed, by
patching :mod:`bdi_ppl.envs.arm.shaft_scene`'s ``BLOCKS`` (the palm's clearance to each wall becomes
``CLEARANCE`` m instead of 15 mm; the centre block keeps the slot's width). The scene is not an env option: this
measured that narrowing the slot does not make BC fail (docs/tasks/, "Calibrating the chapter-3 robot tasks on
BC"), so no option was added. Needs ``--workers 1`` (the patch lives in this process).

    PYTHONPATH=. python benchmarks/probes/ch3_shaft_slot_patch.py 0.004 run experiments/ur5e_shaft_reach_ch3.toml \\
        --methods BC --set loop_config.test_episodes=30 --set loop_config.keep_test_trajectories=30 \\
        --set 'sweep.expert.align_tol=[0.0025]' --out runs/diag_shaft_c4 --workers 1
"""

from __future__ import annotations

import sys

import numpy as np

import bdi_ppl.envs.arm.shaft_reach as sr
import bdi_ppl.envs.arm.shaft_scene as sc


def narrow(clearance: float) -> None:
    """Patch the blocks so that the palm (4 cm along x) has ``clearance`` m to each wall."""
    if not (np.isfinite(clearance) and 0 < clearance <= 0.015):
        raise ValueError(f"clearance must be in (0, 0.015] m; got {clearance!r}")
    half, x, c = 0.02 + clearance, sc.SHAFT_X, sc.CENTRE_Y
    sc.BLOCKS = (("back", np.array([x - half - 0.05, c - 0.25, 0.0]), np.array([x - half, c + 0.25, sc.WALL_TOP])),
                 ("front", np.array([x + half, c - 0.25, 0.0]), np.array([x + half + 0.05, c + 0.25, sc.WALL_TOP])),
                 ("centre", np.array([x - half, c - 0.06, 0.0]), np.array([x + half, c + 0.06, sc.WALL_TOP])))
    sr.BLOCKS = sc.BLOCKS


if __name__ == "__main__":
    narrow(float(sys.argv[1]))
    if sys.argv[2] != "run":
        raise SystemExit("usage: ch3_shaft_slot_patch.py CLEARANCE run CONFIG [bdi-ppl run options]")
    from bdi_ppl.cli import main

    sys.exit(main(sys.argv[2:]))
