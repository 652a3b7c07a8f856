"""Human demonstrations on the 2-D tasks: a pygame window, the person as an ``Expert``, the hand-over of
Figure 3.8, practice (section 5.3), recordings as ``Demonstrations`` and Minari datasets.

Modules: :mod:`~bdi_ppl.teleop.window` (drawing), :mod:`~bdi_ppl.teleop.inputs` (mouse / keyboard / gamepad
events), :mod:`~bdi_ppl.teleop.cue` (the audible cue), :mod:`~bdi_ppl.teleop.human` (``HumanExpert``,
``HandoverGate``, ``HumanMethod``), :mod:`~bdi_ppl.teleop.recorder`, :mod:`~bdi_ppl.teleop.practice`,
:mod:`~bdi_ppl.teleop.minari_io`, :mod:`~bdi_ppl.teleop.replay`, :mod:`~bdi_ppl.teleop.scripted` (a scripted
person for headless runs) and :mod:`~bdi_ppl.teleop.session` (``bdi-ppl teleop``). Needs the ``teleop`` extra
(``pip install 'bdi_ppl[teleop]'``: pygame, minari); importing this package does not import pygame.

Out of scope so far: teleoperating the UR5e tasks in MuJoCo's passive viewer.
"""
