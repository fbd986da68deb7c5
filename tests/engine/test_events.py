"""cosim.engine.events: locating indicator sign changes, against closed-form crossing times."""
import math

import numpy as np
import pytest

from cosim.core.errors import SimulationError
from cosim.engine.events import LOCATION_TOLERANCE, EventStorm, crossed, locate_crossing


def _locate(function, start, end, **kwargs):
    return locate_crossing(function, start, end, function(start), function(end), **kwargs)


def test_crossed_is_the_domain_change_either_way_with_zero_on_the_nonpositive_side():
    assert crossed([1.0, -1.0, 0.5], [-1.0, 1.0, 0.25]) == [0, 1]
    assert crossed([1.0], [0.0]) == [0]  # z <= 0 is the other domain
    assert crossed([0.0], [-3.0]) == []  # both z <= 0
    assert crossed([-0.0], [1e-300]) == [0]


def test_falling_parabola_of_a_dropped_ball_is_located_to_the_tolerance_past_the_crossing():
    g, h0 = 9.81, 1.0
    exact = math.sqrt(2 * h0 / g)

    def height(t):
        return [h0 - 0.5 * g * t * t]

    crossing = _locate(height, 0.45, 0.46)
    assert crossing.before < exact <= crossing.time  # the bracket holds the crossing...
    assert crossing.time - crossing.before <= LOCATION_TOLERANCE  # ...to 1e-12 s
    assert height(crossing.time)[0] <= 0 < height(crossing.before)[0]  # sign changed at .time
    assert crossing.indicators == [0]
    # Illinois converges superlinearly: far fewer calls than bisection's log2(0.01 / 1e-12) = 34
    assert crossing.evaluations < 20


def test_rising_crossing_is_found_like_a_falling_one():
    exact = math.sqrt(2 * 0.5)  # s = t^2 / 2 rises through a = 0.5 at t = 1

    crossing = _locate(lambda t: [0.5 * t * t - 0.5], 0.99, 1.0 + 1e-3)
    # z = 0 at t = 1 is still the z <= 0 domain: the change is just after, and may start at .before
    assert crossing.before <= exact < crossing.time <= exact + LOCATION_TOLERANCE


def test_the_earliest_of_two_indicators_wins_whichever_direction_each_crosses():
    def indicators(t):  # rising at 0.3, falling at 0.7
        return [t - 0.3, 0.7 - t]

    crossing = _locate(indicators, 0.0, 1.0)
    assert crossing.indicators == [0]
    assert 0.3 <= crossing.time <= 0.3 + LOCATION_TOLERANCE
    crossing = _locate(indicators, 0.31, 1.0)
    assert crossing.indicators == [1]
    assert 0.7 <= crossing.time <= 0.7 + 2 * LOCATION_TOLERANCE


def test_two_crossings_between_the_step_ends_of_one_indicator_are_not_seen():
    # no domain change between the ends: the step is crossing-free for the locator (its caller
    # limits the step), and it says so instead of returning a time
    with pytest.raises(ValueError, match="no event indicator changed sign"):
        _locate(lambda t: [(t - 0.4) * (t - 0.6)], 0.0, 1.0)


def test_a_flat_then_steep_indicator_where_regula_falsi_stalls_still_converges():
    exact = 0.999  # z = (t - exact)^9 in sign, very flat near the root: the secant creeps

    crossing = _locate(lambda t: [math.copysign(abs(t - exact) ** 9, t - exact) - 0.0], 0.0, 1.0)
    assert crossing.before < exact <= crossing.time
    assert crossing.time - crossing.before <= LOCATION_TOLERANCE


def test_a_crossing_at_late_time_stops_at_adjacent_floats_when_the_tolerance_is_below_the_spacing():
    start = 1e6  # float spacing there is 1.2e-10 s > 1e-12 s
    exact = start + 0.123456

    crossing = _locate(lambda t: [exact - t], start, start + 1.0)
    assert crossing.before < exact <= crossing.time
    assert crossing.time == np.nextafter(crossing.before, math.inf)


def test_bad_brackets_are_refused():
    with pytest.raises(ValueError, match="end > start"):
        locate_crossing(lambda t: [t], 1.0, 1.0, [1.0], [-1.0])


def test_event_storm_is_many_events_in_a_short_window_and_spread_events_are_not():
    storm = EventStorm("ball", max_events=5, window=1e-6)
    for k in range(20):  # 5 events in any 1.6 microseconds: spread enough
        storm.note(1.0 + k * 4e-7)
    for k in range(4):
        storm.note(2.0 + k * 1e-10)
    with pytest.raises(SimulationError, match=r"^ball: event storm: 5 state events between t = 2 s and 2.0000000004 s"):
        storm.note(2.0 + 4e-10)
