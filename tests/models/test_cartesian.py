"""Trajectories P and V of seed 003: Cartesian path -> inverse kinematics -> cubic spline."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from controller_models.cartesian import (
    PATHS,
    RevoluteCartesianReference,
    joint_spline,
    path_point,
    quintic_timing,
    start_configuration,
)
from plant_models.base import ParameterError
from plant_models.revolute import LINKS_CH2, LINKS_CH5, forward_kinematics


def sampled(ref: RevoluteCartesianReference, times: np.ndarray) -> dict[str, np.ndarray]:
    out = {name: [] for name in ("q_ref", "qd_ref", "qdd_ref", "p_ref")}
    for t in times:
        ref.evaluate(float(t))
        for name in out:
            out[name].append(ref.output[name].copy())
    return {name: np.array(v) for name, v in out.items()}


@pytest.mark.parametrize("path", sorted(PATHS))
@pytest.mark.parametrize("links", [LINKS_CH5, LINKS_CH2])
def test_joint_reference_follows_the_cartesian_path(path, links):
    T = 2.0
    ref = RevoluteCartesianReference(path=path, T=T, l1=links[0], l2=links[1], knots=101)
    knot_times = np.linspace(0.0, T, 101)
    at_knots = sampled(ref, knot_times[1:-1])
    expected = path_point(path, quintic_timing(knot_times[1:-1] / T))
    assert np.allclose(at_knots["p_ref"], expected, atol=1e-12)  # IK then FK at the knots
    between = np.linspace(0.0, T, 1733)[1:-1]
    tip = forward_kinematics(sampled(ref, between)["q_ref"], *links)
    assert np.max(np.linalg.norm(tip - path_point(path, quintic_timing(between / T)), axis=1)) < 1e-4


@pytest.mark.parametrize("path", sorted(PATHS))
def test_spline_is_twice_continuously_differentiable_and_clamped(path):
    T = 1.0
    ref = RevoluteCartesianReference(path=path, T=T)
    spline = ref.spline
    inner = spline.x[1:-1]
    eps = 1e-9
    for order in (0, 1, 2):
        left, right = spline(inner - eps, order), spline(inner + eps, order)
        assert np.max(np.abs(left - right)) < 1e-5
    assert np.allclose(spline(np.array([0.0, T]), 1), 0.0, atol=1e-12)
    times = np.linspace(1e-4, T - 1e-4, 301)
    values = sampled(ref, times)
    check = CubicSpline(spline.x, spline(spline.x), bc_type="clamped")  # rebuilt independently
    assert np.allclose(values["q_ref"], check(times), atol=1e-12)
    assert np.allclose(values["qd_ref"], check(times, 1), atol=1e-10)
    assert np.allclose(values["qdd_ref"], check(times, 2), atol=1e-8)


def test_reference_rests_before_and_after_the_motion():
    ref = RevoluteCartesianReference(path="P", T=1.0, t0=0.5)
    before, after = sampled(ref, np.array([0.0, 0.5]))["q_ref"], sampled(ref, np.array([1.5, 3.0]))
    assert np.allclose(before, start_configuration("P"))
    assert np.allclose(after["q_ref"], ref.spline(1.0))
    assert np.all(after["qd_ref"] == 0.0) and np.all(after["qdd_ref"] == 0.0)


def test_velocity_profile_of_trajectory_v_matches_the_thesis():
    # 5.2.3: "When T = 1s, the maximum joint velocity is around 4.5 rad/s ... T = 3s, the
    # maximum joint velocity reduces to about 1.5 rad/s."
    times = np.linspace(0.0, 1.0, 20001)
    fast = np.abs(joint_spline("V", 1.0, *LINKS_CH5)(times, 1)).max()
    slow = np.abs(joint_spline("V", 3.0, *LINKS_CH5)(3.0 * times, 1)).max()
    assert 4.0 < fast < 5.0
    assert slow == pytest.approx(fast / 3.0, rel=1e-9)  # the same path, time scaled by 3
    moderate = np.abs(joint_spline("P", 1.0, *LINKS_CH5)(times, 1)).max()
    assert moderate < 0.6 * fast


def test_bad_parameters_are_reported():
    with pytest.raises(ParameterError, match="path"):
        RevoluteCartesianReference(path="Q")
    with pytest.raises(ParameterError, match="elbow"):
        RevoluteCartesianReference(elbow="sideways")
    with pytest.raises(ParameterError, match="reach"):
        RevoluteCartesianReference(path="V", l1=0.3, l2=0.3)
