"""Human demonstrations on the 2-D and UR5e tasks: a pygame window, the person as an ``Expert``, the hand-over
of Figure 3.8, practice (section 5.3, 2-D tasks), recordings as ``Demonstrations`` and Minari datasets.

Modules: :mod:`~bdi_ppl.teleop.window` (drawing a 2-D task), :mod:`~bdi_ppl.teleop.arm_window` (a UR5e
task: MuJoCo's view offscreen or in the passive viewer), :mod:`~bdi_ppl.teleop.velocity` (the task's input
channels), :mod:`~bdi_ppl.teleop.inputs` (mouse / keyboard / gamepad events), :mod:`~bdi_ppl.teleop.cue`
(the audible cue), :mod:`~bdi_ppl.teleop.human` (``HumanExpert``, ``HandoverGate``, ``HumanMethod``),
:mod:`~bdi_ppl.teleop.recorder`, :mod:`~bdi_ppl.teleop.practice`,
:mod:`~bdi_ppl.teleop.minari_io`, :mod:`~bdi_ppl.teleop.replay`, :mod:`~bdi_ppl.teleop.scripted` (a scripted
person for headless runs) and :mod:`~bdi_ppl.teleop.session` (``bdi-ppl teleop``). Needs the ``teleop`` extra
(``pip install 'bdi_ppl[teleop]'``: pygame, minari); importing this package does not import pygame.

MuJoCo's passive viewer (``--viewer passive``) needs a real display and is not exercised headless; the
default UR5e path (offscreen frames in the pygame window) is.
"""
