"""Base class of the control laws and helpers for declaring their interface.

A controller is a discrete-time system sampled at the communication step: ``evaluate(t)``
computes the command from the inputs of the instant (direct feedthrough) and the internal
state; ``advance(t, dt)`` updates the internal state (integrators, adaptation laws) once
per step. The master holds the command constant until the next step (zero-order hold).
"""
from __future__ import annotations

from typing import Any

from plant_models.base import Model, Parameter, ParameterError, Plant, Port

__all__ = ["Controller", "tracking_inputs", "joint_ports", "nominal_parameters", "nominal_model"]


class Controller(Model):
    """A sampled control law with direct feedthrough from its inputs to its outputs."""

    kind = "controller"
    feedthrough = True


def tracking_inputs(n: int, unit: str | tuple[str, ...] = "rad",
                    position: float | tuple[float, ...] = 0.0) -> tuple[Port, ...]:
    """The standard inputs of a joint-space tracking controller (DESIGN.md contract).

    ``position`` is the start value of ``q_ref`` and ``q`` (velocities and accelerations
    start at 0): before its inputs are set, the controller sees its plant at rest there and
    is asked to hold it.
    """

    def derived(suffix: str) -> str | tuple[str, ...]:
        if isinstance(unit, tuple):
            return tuple(u + suffix for u in unit)
        return unit + suffix

    return (
        Port("q_ref", n, unit, "desired joint position", start=position),
        Port("qd_ref", n, derived("/s"), "desired joint velocity"),
        Port("qdd_ref", n, derived("/s2"), "desired joint acceleration"),
        Port("q", n, unit, "measured joint position", start=position),
        Port("qd", n, derived("/s"), "measured joint velocity"),
    )


def nominal_parameters(plant: type[Plant]) -> tuple[Parameter, ...]:
    """The plant's physical parameters, redeclared as the controller's nominal model.

    A scenario sets them independently of the plant's (for instance to 90 % of the true
    values) to model structured uncertainty.
    """
    return tuple(
        Parameter(p.name, p.default, p.unit, f"nominal model: {p.description}", p.min, p.max,
                  group="physical")
        for p in plant.parameters
        if p.group == "physical"
    )


def joint_ports(plant: type[Plant], command: str = "tau") -> tuple[tuple[Port, ...], Port]:
    """Tracking inputs and the command output of a controller for ``plant``.

    Sizes and units follow the plant's ``q`` output and its ``command`` input
    (``tau``, ``v`` or ``F``). The positions start at the plant's default initial position
    ``q0``: an engine's first exchange reads a controller before it has set its inputs
    (Jacobi, libcosim, ecos), and a controller that only accepts positions in the plant's
    working range (the continuum robot's) must be able to answer it.
    """
    q_port = next(p for p in plant.outputs if p.name == "q")
    cmd_port = next(p for p in plant.inputs if p.name == command)
    q0 = next((p.default for p in plant.parameters if p.name == "q0"), 0.0)
    return tracking_inputs(q_port.size, q_port.unit, position=q0), Port(
        command, cmd_port.size, cmd_port.unit, f"commanded {cmd_port.description}")


def nominal_model(controller: Model, plant: type[Plant], **overrides: Any) -> Plant:
    """The controller's nominal copy of ``plant``, built from the controller's own values of
    the plant's physical parameters (see :func:`nominal_parameters`).

    ``overrides`` set non-physical parameters of the copy (an initial state that satisfies
    the plant's checks, say). A bad nominal value is reported as the controller's.
    """
    values = {p.name: getattr(controller.p, p.name) for p in plant.parameters if p.group == "physical"}
    try:
        return plant(**values, **overrides)
    except ParameterError as error:
        raise ParameterError(f"{controller.name} (nominal model): {error}") from None
