"""The audible hand-over cue: a short generated tone through ``pygame.mixer``.

With no audio device the cue degrades to silence and says so once in the log (the visible cue, the
window's flashing border, still works). ``SDL_AUDIODRIVER=dummy`` gives a silent device for tests.
"""

from __future__ import annotations

import logging

import numpy as np

__all__ = ["ToneCue", "tone_samples"]

log = logging.getLogger(__name__)


def tone_samples(frequency_hz: float, duration_s: float, sample_rate: int, channels: int,
                 volume: float = 0.4) -> np.ndarray:
    """``[n, channels]`` int16 samples of a sine tone with 10 ms linear fade in/out (no clicks)."""
    if not (frequency_hz > 0 and duration_s > 0 and sample_rate > 0 and channels >= 1 and 0 <= volume <= 1):
        raise ValueError(f"tone needs frequency_hz > 0, duration_s > 0, sample_rate > 0, channels >= 1 and "
                         f"volume in [0, 1]; got {frequency_hz}, {duration_s}, {sample_rate}, {channels}, {volume}")
    n = max(int(sample_rate * duration_s), 1)
    t = np.arange(n) / sample_rate
    wave = np.sin(2 * np.pi * frequency_hz * t)
    fade = min(int(0.01 * sample_rate), n // 2)
    if fade:
        ramp = np.linspace(0.0, 1.0, fade)
        wave[:fade] *= ramp
        wave[-fade:] *= ramp[::-1]
    mono = (volume * 32767 * wave).astype(np.int16)
    return np.repeat(mono[:, None], channels, axis=1)


class ToneCue:
    """``play()`` sounds the hand-over tone (or nothing, if there is no audio device); ``count`` is how
    many cues were given (sound or not)."""

    def __init__(self, frequency_hz: float = 880.0, duration_s: float = 0.15) -> None:
        self.frequency_hz, self.duration_s = frequency_hz, duration_s
        self.count = 0
        self.sound = None
        self.available = False
        try:
            import pygame

            if not pygame.mixer.get_init():
                pygame.mixer.init()
            rate, size, channels = pygame.mixer.get_init()
            if abs(size) != 16:
                raise RuntimeError(f"mixer sample size {size} bits (need 16)")
            self.sound = pygame.sndarray.make_sound(tone_samples(frequency_hz, duration_s, rate, channels))
            self.available = True
        except Exception as e:  # no device, no SDL audio, a mixer pygame was built without
            log.warning("teleop: no audio device (%s); the hand-over cue is visible only", e)

    def play(self) -> None:
        self.count += 1
        if self.sound is not None:
            self.sound.play()
