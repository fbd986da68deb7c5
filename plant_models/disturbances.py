"""Disturbance sources: a square pulse train and band-limited white noise.

Each source outputs ``tau_dist[i]`` (DESIGN.md contract) and exists in three sizes whose
units match the ``tau_dist`` inputs of the plants, as the joint references do:

====================  ========  ===============================================
suffix                channels  units (plant)
====================  ========  ===============================================
``_3``                3         N.m, N.m, N -- SCARA (revolute, revolute, prismatic)
``_3r``               3         N.m, N.m, N.m -- three-revolute arm of seed 003
``_6``                6         N, N, N, N.m, N.m, N.m -- generalized forces of the
                                continuum robot, q = (s1, s2, s3, th1, th2, th3)
====================  ========  ===============================================

Both sources are pure functions of time: ``evaluate(t)`` may be called any number of
times, in any order, and gives the same value for the same ``t`` whatever the
communication step.

Square pulse (Simulink "Pulse Generator", time based)
    ``tau_dist = offset + amplitude`` while ``t >= delay`` and
    ``(t - delay) mod period < duty * period``, else ``offset`` (also before ``delay``).
    ``duty`` is the pulse width as a fraction of the period (Simulink takes percent);
    ``offset`` is an addition to Simulink's block, which has none. The defaults are the
    disturbance of seed 004's simulation 3: amplitude 1, period 5 s, duty 0.5 (Simulink's
    default pulse width of 50 %), no delay, no offset.

Band-limited white noise (Simulink "Band-Limited White Noise")
    A zero-order-held sequence of independent zero-mean Gaussian samples, one every
    ``Ts`` seconds: ``tau_dist(t) = sqrt(power / Ts) * z_k`` for ``k = floor(t / Ts)``,
    with ``power`` the height of the two-sided power spectral density ("noise power"),
    so the samples have variance ``power / Ts``. ``z_k`` of channel ``i`` is drawn from
    numpy's default generator seeded with ``(seed, i, k // BLOCK)``: blocks of
    :data:`NOISE_BLOCK` samples are generated on demand, so any instant can be evaluated
    directly, and channel ``i`` has the same sequence in every variant. The seed is an
    explicit integer parameter; the same seed gives the same run.

Instants within :data:`TIME_TOLERANCE` (relative to the period or sample time) before a
switching edge or sample instant count as on it, so that ``t = k * h`` computed in
floating point (``5000 * 0.001``) lands on the intended side of an edge at ``t = 5``.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from plant_models import ops
from plant_models.base import Parameter, ParameterError, Port, Source

__all__ = [
    "TIME_TOLERANCE",
    "NOISE_BLOCK",
    "SquarePulse",
    "BandLimitedWhiteNoise",
    "SquarePulse3",
    "SquarePulse3R",
    "SquarePulse6",
    "BandLimitedWhiteNoise3",
    "BandLimitedWhiteNoise3R",
    "BandLimitedWhiteNoise6",
]

TIME_TOLERANCE = 1e-9
"""Fraction of a period (sample time) by which an instant may precede an edge and count as on it."""

NOISE_BLOCK = 1024
"""Noise samples generated per seeding of the random generator."""

VARIANTS: dict[str, tuple[str, ...]] = {
    "3": ("N.m", "N.m", "N"),
    "3r": ("N.m", "N.m", "N.m"),
    "6": ("N", "N", "N", "N.m", "N.m", "N.m"),
}


class SquarePulse(Source):
    """Periodic rectangular pulse per channel (Simulink Pulse Generator semantics)."""

    kind = "disturbance"
    channels: ClassVar[int]

    def setup(self) -> None:
        p = self.p
        for i in range(self.channels):
            ops.require(p.period[i] > 0.0, f"{self.name}.period[{i + 1}] = {{:g}} must be > 0", p.period[i])
        # per channel: amplitude, period, duty, delay, offset
        self._channels = list(zip(*(getattr(p, k).tolist() for k in ("amplitude", "period", "duty", "delay", "offset"))))
        self._out = self.output["tau_dist"]

    def evaluate(self, t: float) -> None:
        for i, (amplitude, period, duty, delay, offset) in enumerate(self._channels):
            cycles = (t - delay) / period
            phase = cycles - ops.floor(cycles + TIME_TOLERANCE)
            high = ops.logic_and(cycles >= -TIME_TOLERANCE, phase < duty - TIME_TOLERANCE)
            self._out[i] = offset + ops.if_else(high, amplitude, 0.0)


class BandLimitedWhiteNoise(Source):
    """Zero-order-held Gaussian white noise per channel (Simulink block semantics)."""

    kind = "disturbance"
    channels: ClassVar[int]

    def setup(self) -> None:
        p = self.p
        if p.Ts <= 0.0:
            raise ParameterError(f"{self.name}.Ts = {p.Ts:g} must be > 0")
        self._std = np.sqrt(np.array(p.power, dtype=float) / p.Ts)
        self._out = self.output["tau_dist"]
        self._blocks: dict[tuple[int, int], np.ndarray] = {}

    def sample_index(self, t: float) -> int:
        """Index ``k`` of the sample held at time ``t``."""
        return math.floor(t / self.p.Ts + TIME_TOLERANCE)

    def samples(self, channel: int, first: int, count: int) -> np.ndarray:
        """Unit-variance samples ``z_first ... z_{first+count-1}`` of ``channel`` (0-based)."""
        out = np.empty(count)
        for n, k in enumerate(range(first, first + count)):
            block, offset = divmod(k, NOISE_BLOCK)
            out[n] = self._block(channel, block)[offset]
        return out

    def _block(self, channel: int, block: int) -> np.ndarray:
        key = (channel, block)
        values = self._blocks.get(key)
        if values is None:
            # A memo of a deterministic function of (seed, channel, block), not model state.
            if len(self._blocks) > 4 * self.channels:
                self._blocks.clear()
            block_key = 2 * block if block >= 0 else -2 * block - 1
            rng = np.random.default_rng([self.p.seed, channel, block_key])
            values = self._blocks[key] = rng.standard_normal(NOISE_BLOCK)
        return values

    def evaluate(self, t: float) -> None:
        block, offset = divmod(self.sample_index(t), NOISE_BLOCK)
        for i in range(self.channels):
            self._out[i] = self._std[i] * self._block(i, block)[offset]


def _square_pulse_class(suffix: str) -> type[SquarePulse]:
    units = VARIANTS[suffix]
    n = len(units)

    def vec(value: float) -> tuple[float, ...]:
        return (value,) * n

    doc = (f"square pulse train on {n} channels ({', '.join(units)}), Simulink Pulse Generator; "
           "defaults: seed 004 simulation 3 (1, period 5 s, 50 %)")
    parameters = (
        Parameter("amplitude", vec(1.0), units, "pulse height above the offset", group="control"),
        Parameter("period", vec(5.0), "s", "pulse period", group="control"),
        Parameter("duty", vec(0.5), "1", "pulse width as a fraction of the period", min=0.0, max=1.0,
                  group="control"),
        Parameter("delay", vec(0.0), "s", "phase delay: time of the first rising edge", group="control"),
        Parameter("offset", vec(0.0), units, "value between pulses (and before the delay)",
                  group="control"),
    )
    outputs = (Port("tau_dist", n, units, "disturbance torque/force"),)
    return type(
        f"SquarePulse{suffix.upper()}", (SquarePulse,),
        {"__doc__": doc, "__module__": __name__, "name": f"square_pulse_{suffix}", "channels": n,
         "description": doc, "parameters": parameters, "outputs": outputs},
    )


def _noise_class(suffix: str) -> type[BandLimitedWhiteNoise]:
    units = VARIANTS[suffix]
    n = len(units)
    doc = (f"band-limited white noise on {n} channels ({', '.join(units)}), Simulink semantics: "
           "ZOH Gaussian samples of variance power/Ts")
    power_units = tuple(f"{u}2.s" if u == "N" else "N2.m2.s" for u in units)
    parameters = (
        Parameter("power", (0.1,) * n, power_units,
                  "noise power: height of the two-sided PSD (sample variance = power / Ts)", min=0.0,
                  group="control"),
        Parameter("Ts", 0.1, "s", "sample time of the zero-order-held sequence", group="control"),
        Parameter("seed", 23341, "", "seed of the random sequence (non-negative integer)", min=0,
                  group="control"),
    )
    outputs = (Port("tau_dist", n, units, "disturbance torque/force"),)
    return type(
        f"BandLimitedWhiteNoise{suffix.upper()}", (BandLimitedWhiteNoise,),
        {"__doc__": doc, "__module__": __name__, "name": f"band_limited_noise_{suffix}", "channels": n,
         "description": doc, "parameters": parameters, "outputs": outputs},
    )


SquarePulse3 = _square_pulse_class("3")
SquarePulse3R = _square_pulse_class("3r")
SquarePulse6 = _square_pulse_class("6")
BandLimitedWhiteNoise3 = _noise_class("3")
BandLimitedWhiteNoise3R = _noise_class("3r")
BandLimitedWhiteNoise6 = _noise_class("6")
