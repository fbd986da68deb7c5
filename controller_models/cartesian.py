"""Cartesian trajectories P and V of seed 003 (thesis 5.2.1), splined in joint space.

The thesis: "The trajectory used for simulation is first chosen in Cartesian space, then
the Cartesian coordinates are converted into the coordinates in the joint space, finally
using the cubic spline to get the joint velocity profile." The paths themselves appear
only in Fig. 5-1, which the OCR text lacks; the two below are designed from every word
the text says about them (docs/fidelity.md):

``"P"`` (moderate; "the joint velocities of the joint are moderate, the robot
    configuration changes moderately")
    A straight line from ``(0.471, -0.272, -0.161)`` to ``(0.225, 0.130, -0.175)`` m: from
    (-30, 70, -65) deg to (30, 85, -75) deg in joint space with the ch. 5 links. With
    T = 1 s the peak joint speeds are about 2.3, 0.6, 0.4 rad/s.
``"V"`` (fast; "high velocity and greatly changed configuration", "a joint velocity of
    about 4.5 rad/s", "all three joints move around all the possible angular positions")
    A helical arc about the base axis: azimuth -70 deg -> +70 deg, horizontal reach
    0.719 -> 0.091 m and height -0.049 -> -0.197 m, all linear in the path parameter: from
    (-70, 70, -50) deg to (70, 88, -85) deg. With T = 1 s the peak joint speeds are
    about 4.6, 0.9, 1.0 rad/s; with T = 3 s a third of that (thesis: "about 1.5 rad/s").

Both keep link 1 steep and link 2 pointing down (the tip below the shoulder), where the
gravity torques stay inside what the thesis' fuzzy controllers can deliver (GU: +-100 N.m
per sample); the thesis' small steady errors imply such low loads (docs/fidelity.md).

Timing: the path parameter follows the rest-to-rest quintic ``s = 10 u^3 - 15 u^4 + 6 u^5``,
``u = (t - t0) / T``. ``knots`` points equally spaced in time are converted with
:func:`plant_models.revolute.inverse_kinematics` (base facing the tip, elbow up) and
joined by a clamped cubic spline per joint (``scipy.interpolate.CubicSpline``, zero
velocity at both ends; position, velocity and acceleration continuous inside). Before
``t0`` and after ``t0 + T`` the reference rests at the end points.
"""
from __future__ import annotations

import bisect
import math
from typing import Callable

import numpy as np
from scipy.interpolate import CubicSpline

from plant_models.base import Parameter, ParameterError, Port, Source
from plant_models.revolute import LINKS_CH5, inverse_kinematics, tip_position

__all__ = ["PATHS", "path_point", "quintic_timing", "joint_spline", "start_configuration",
           "RevoluteCartesianReference"]

Path = Callable[[np.ndarray], np.ndarray]


def _straight_line(start: tuple[float, float, float], end: tuple[float, float, float]) -> Path:
    a, b = np.array(start), np.array(end)
    return lambda s: a + np.multiply.outer(s, b - a)


def _helix(azimuth: tuple[float, float], reach: tuple[float, float],
           height: tuple[float, float]) -> Path:
    phi0, phi1 = (math.radians(a) for a in azimuth)

    def point(s: np.ndarray) -> np.ndarray:
        phi = phi0 + (phi1 - phi0) * s
        rho = reach[0] + (reach[1] - reach[0]) * s
        z = height[0] + (height[1] - height[0]) * s
        return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=-1)

    return point


PATHS: dict[str, Path] = {
    "P": _straight_line((0.471, -0.272, -0.161), (0.225, 0.130, -0.175)),
    "V": _helix(azimuth=(-70.0, 70.0), reach=(0.719, 0.091), height=(-0.049, -0.197)),
}
"""Cartesian paths ``s in [0, 1] -> (x, y, z)`` in m, base frame (origin at joint 2, z up)."""


def path_point(path: str, s: np.ndarray | float) -> np.ndarray:
    """Point(s) of the named Cartesian path at path parameter ``s`` in [0, 1]."""
    try:
        return PATHS[path](np.asarray(s, dtype=float))
    except KeyError:
        raise ParameterError(f"path = {path!r} is not a path; valid: {', '.join(PATHS)}") from None


def quintic_timing(u: np.ndarray | float) -> np.ndarray:
    """Rest-to-rest timing law ``10 u^3 - 15 u^4 + 6 u^5`` for ``u`` clipped to [0, 1]."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u)


def joint_spline(path: str, T: float, l1: float, l2: float, elbow: str = "up",
                 knots: int = 101) -> CubicSpline:
    """Clamped cubic spline of the joint angles along ``path`` over ``[0, T]``.

    Parameters
    ----------
    path : {"P", "V"}
    T : float
        Duration of the motion (s).
    l1, l2 : float
        Link lengths (must be the plant's).
    elbow : {"up", "down"}
        Inverse-kinematics branch.
    knots : int
        Number of knots equally spaced in time (at least 4).

    Returns
    -------
    scipy.interpolate.CubicSpline
        ``spline(t)`` is (3,) joint angles in rad, ``spline(t, 1)`` velocities.
    """
    if knots < 4:
        raise ParameterError(f"knots = {knots} must be at least 4")
    if not T > 0.0:
        raise ParameterError(f"T = {T:g} s must be positive")
    times = np.linspace(0.0, T, knots)
    points = path_point(path, quintic_timing(times / T))
    angles = inverse_kinematics(points, l1, l2, elbow)
    return CubicSpline(times, angles, axis=0, bc_type="clamped")


def start_configuration(path: str, l1: float = LINKS_CH5[0], l2: float = LINKS_CH5[1],
                        elbow: str = "up") -> np.ndarray:
    """Joint angles at the start of ``path``: the plant's ``q0`` for a run without initial error."""
    return inverse_kinematics(path_point(path, 0.0), l1, l2, elbow)


class RevoluteCartesianReference(Source):
    """Reference joint trajectories P / V of 003 for the revolute arm (Cartesian path, IK, cubic spline)."""

    name = "revolute_cartesian_reference"
    kind = "reference"
    description = ("003 trajectories P and V: Cartesian path, inverse kinematics, clamped cubic "
                   "spline in joint space")
    parameters = (
        Parameter("path", "P", "", "Cartesian path: 'P' (moderate) or 'V' (fast)", group="control"),
        Parameter("T", 1.0, "s", "duration of the motion along the path", min=1e-3, group="control"),
        Parameter("t0", 0.0, "s", "start time of the motion", group="control"),
        Parameter("l1", LINKS_CH5[0], "m", "length of link 1 (must match the plant)", min=1e-3),
        Parameter("l2", LINKS_CH5[1], "m", "length of link 2 (must match the plant)", min=1e-3),
        Parameter("elbow", "up", "", "inverse-kinematics branch: 'up' or 'down'", group="control"),
        Parameter("knots", 101, "", "spline knots equally spaced in time", min=4, group="numerical"),
    )
    outputs = (
        Port("q_ref", 3, ("rad", "rad", "rad"), "desired joint angle"),
        Port("qd_ref", 3, ("rad/s", "rad/s", "rad/s"), "desired joint velocity"),
        Port("qdd_ref", 3, ("rad/s2", "rad/s2", "rad/s2"), "desired joint acceleration"),
        Port("p_ref", 3, ("m", "m", "m"), "tip position of the desired joint angles"),
    )

    def setup(self) -> None:
        p = self.p
        spline = joint_spline(p.path, p.T, p.l1, p.l2, p.elbow, p.knots)
        self.spline = spline
        self._breaks = spline.x.tolist()
        # per interval, per joint: the cubic's coefficients (c3, c2, c1, c0) in powers of t - break
        self._cubics = spline.c.transpose(1, 2, 0).tolist()
        self._start = spline(0.0).tolist()
        self._end = spline(p.T).tolist()
        self._q, self._qd, self._qdd = (self.output[k] for k in ("q_ref", "qd_ref", "qdd_ref"))
        self._p = self.output["p_ref"]

    def evaluate(self, t: float) -> None:
        tau = t - self.p.t0
        if tau <= 0.0 or tau >= self.p.T:
            q = self._start if tau <= 0.0 else self._end
            self._q[:] = q
            self._qd[:] = 0.0
            self._qdd[:] = 0.0
        else:
            k = min(bisect.bisect_right(self._breaks, tau) - 1, len(self._breaks) - 2)
            h = tau - self._breaks[k]
            cubics = self._cubics[k]
            self._q[:] = q = [((c3 * h + c2) * h + c1) * h + c0 for c3, c2, c1, c0 in cubics]
            self._qd[:] = [(3.0 * c3 * h + 2.0 * c2) * h + c1 for c3, c2, c1, _ in cubics]
            self._qdd[:] = [6.0 * c3 * h + 2.0 * c2 for c3, c2, _, _ in cubics]
        self._p[:] = tip_position(*q, self.p.l1, self.p.l2)
