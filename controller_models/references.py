"""Joint-space reference trajectories: step, quintic point-to-point and sinusoid per joint.

Every joint ``i`` has its own profile, chosen by the string parameter ``profile[i]``:

``"step"``
    ``q0`` before ``t0``, ``q1`` from ``t0`` on; velocity and acceleration zero.
``"quintic"``
    Rest-to-rest motion from ``q0`` to ``q1`` between ``t0`` and ``t0 + T`` with the
    quintic ``10 s^3 - 15 s^4 + 6 s^5`` (``s = (t - t0) / T``): position, velocity and
    acceleration continuous, zero velocity and acceleration at both ends.
``"sinusoid"``
    ``q0 + A sin(omega (t - t0) + phi)`` from ``t0`` on, and its value at ``t0`` before.
    ``phi = -pi/2`` with ``q0 = A`` gives ``A (1 - cos omega t)``: starting at rest from 0.

The outputs follow DESIGN.md's contract: ``q_ref[i]``, ``qd_ref[i]``, ``qdd_ref[i]``.
"""
from __future__ import annotations

from typing import ClassVar

from plant_models import ops
from plant_models.base import Parameter, Port, Source

PROFILES = ("step", "quintic", "sinusoid")

# Every profile takes the same arguments (one joint's parameters), so that a standalone FMU
# can choose among them by the string parameter at initialisation (plant_models.ops.select).


def _step(t: float, q0: float, q1: float, t0: float, duration: float, amplitude: float, omega: float,
          phase: float) -> tuple[float, float, float]:
    """``q0`` before ``t0``, ``q1`` from ``t0`` on, at rest."""
    return ops.if_else(t >= t0, q1, q0), 0.0, 0.0


def _quintic(t: float, q0: float, q1: float, t0: float, duration: float, amplitude: float, omega: float,
             phase: float) -> tuple[float, float, float]:
    """Rest to rest from ``q0`` to ``q1`` over ``[t0, t0 + duration]``."""
    s = ops.fmin(ops.fmax((t - t0) / duration, 0.0), 1.0)
    span = q1 - q0
    position = q0 + span * s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    # s is clamped to [0, 1], where both polynomials vanish: no branch needed (``+ 0.0`` turns
    # the -0.0 of a negative span at rest into the 0.0 a branch returned; exact elsewhere)
    velocity = span / duration * 30.0 * s * s * (1.0 - s) ** 2 + 0.0
    acceleration = span / duration**2 * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) + 0.0
    return position, velocity, acceleration


def _sinusoid(t: float, q0: float, q1: float, t0: float, duration: float, amplitude: float, omega: float,
              phase: float) -> tuple[float, float, float]:
    """``q0 + amplitude sin(omega (t - t0) + phase)`` from ``t0`` on, its value at ``t0`` before."""
    tau = ops.fmax(t - t0, 0.0)
    angle = omega * tau + phase
    position = q0 + amplitude * ops.sin(angle)
    started = t >= t0  # a bool on floats, a 0/1 expression on symbols: no branch, no call
    return (position, amplitude * omega * ops.cos(angle) * started,
            -amplitude * omega * omega * ops.sin(angle) * started)


_PROFILE_VALUE = {"step": _step, "quintic": _quintic, "sinusoid": _sinusoid}
"""Each profile's position, velocity and acceleration at ``t``, from one joint's parameters."""


class JointReference(Source):
    """Per-joint reference profiles; subclasses fix the number of joints and the units."""

    kind = "reference"
    joints: ClassVar[int]

    def setup(self) -> None:
        p = self.p
        for i, profile in enumerate(p.profile, start=1):
            if not ops.TRACING:  # traced, a profile is a choice among PROFILES by construction
                ops.require(profile in PROFILES, "{}.profile[{}] = {!r} is not a profile; valid: {}",
                            self.name, i, profile, ", ".join(PROFILES))
            ops.require(ops.logic_or(profile != "quintic", p.T[i - 1] > 0.0),
                        f"{self.name}.T[{i}] must be positive for a quintic profile")
        self._profiles = []  # per joint: its profile's function and that joint's parameters
        columns = [getattr(p, name).tolist() for name in ("q0", "q1", "t0", "T", "A", "omega", "phi")]
        for i in range(self.joints):
            constants = tuple(column[i] for column in columns)
            self._profiles.append((ops.select(p.profile[i], _PROFILE_VALUE), constants))
        self._q, self._qd, self._qdd = (self.output[k] for k in ("q_ref", "qd_ref", "qdd_ref"))

    def evaluate(self, t: float) -> None:
        for i, (value, constants) in enumerate(self._profiles):
            self._q[i], self._qd[i], self._qdd[i] = value(t, *constants)


def _reference_class(class_name: str, joints: int, units: tuple[str, ...], name: str,
                     doc: str) -> type[JointReference]:
    def vec(value: float) -> tuple[float, ...]:
        return (value,) * joints

    rate = tuple(u + "/s" for u in units)
    parameters = (
        Parameter("profile", ("step",) * joints, "", "profile per joint: step, quintic or sinusoid",
                  group="control", choices=PROFILES),
        Parameter("q0", vec(0.0), units, "initial value (step, quintic) or offset (sinusoid)",
                  group="control"),
        Parameter("q1", vec(0.0), units, "final value (step, quintic)", group="control"),
        Parameter("t0", vec(0.0), "s", "start time of the motion", group="control"),
        Parameter("T", vec(1.0), "s", "duration of the quintic motion", group="control"),
        Parameter("A", vec(0.0), units, "sinusoid amplitude", group="control"),
        Parameter("omega", vec(1.0), "rad/s", "sinusoid angular frequency", group="control"),
        Parameter("phi", vec(0.0), "rad", "sinusoid phase at t0", group="control"),
    )
    outputs = (
        Port("q_ref", joints, units, "desired joint position"),
        Port("qd_ref", joints, rate, "desired joint velocity"),
        Port("qdd_ref", joints, tuple(u + "/s2" for u in units), "desired joint acceleration"),
    )
    return type(
        class_name, (JointReference,),
        {"__doc__": doc, "__module__": __name__, "name": name, "joints": joints,
         "description": doc, "parameters": parameters, "outputs": outputs},
    )


JointReference3 = _reference_class(
    "JointReference3", 3, ("rad", "rad", "m"), "joint_reference_3",
    "step / quintic / sinusoid reference for three joints (RRP units: rad, rad, m)")
JointReference3R = _reference_class(
    "JointReference3R", 3, ("rad", "rad", "rad"), "joint_reference_3r",
    "step / quintic / sinusoid reference for three revolute joints (rad)")
JointReference6 = _reference_class(
    "JointReference6", 6, ("m", "m", "m", "rad", "rad", "rad"), "joint_reference_6",
    "step / quintic / sinusoid reference for the continuum robot q = (s1, s2, s3, th1, th2, th3)")
