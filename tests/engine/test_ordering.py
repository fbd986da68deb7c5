"""Evaluation order and feedthrough (cosim/engine/ordering.py)."""
from __future__ import annotations

import re

from fmpy import read_model_description
from helpers.fmu_files import rewritten

from cosim.engine.fmu_info import read_fmu
from cosim.engine.ordering import Feedthrough, fmu_feedthrough, schedule
from cosim.fmu.build import build_fmus


def _without_dependencies(text: str) -> str:
    return re.sub(r' dependencies(Kind)?="[^"]*"', "", text)


def test_feedthrough_components_are_ordered_after_the_ones_that_feed_them():
    """ordering-successors. Three declared feedthrough components in a chain c -> a -> b,
    listed b, a, c: Gauss-Seidel must evaluate c, a, b (each after its predecessor)."""
    direct = Feedthrough(True, "declared")
    order = schedule(["b", "a", "c"], {n: "controller" for n in "abc"}, {n: direct for n in "abc"},
                     [(("c", "y"), ("a", "u")), (("a", "y"), ("b", "u"))], "gauss-seidel")
    assert order.feedthrough == ("c", "a", "b")


def test_outputs_without_dependencies_feed_through_unless_they_are_states(tmp_path):
    """feedthrough-states, fmi3-feedthrough-missing-dependencies. FMI 3.0: an output without
    a dependencies attribute depends on every input -- unless it is a continuous state, which
    only integration sets. A plant's FMU so edited still does not feed through; a controller's
    does (assumed, since nothing declared it)."""
    plant, controller = (build_fmus([name], tmp_path, fmi_version=3)[0]
                         for name in ("scara", "scara_computed_torque"))
    plant = rewritten(plant, tmp_path / "plant.fmu", _without_dependencies)
    controller = rewritten(controller, tmp_path / "controller.fmu", _without_dependencies)
    assert all(u.dependencies is None for u in read_model_description(str(plant)).outputs)
    assert fmu_feedthrough(plant) == Feedthrough(False, "declared")
    assert read_fmu(plant).feedthrough is False
    assert fmu_feedthrough(controller) == Feedthrough(True, "assumed")
    assert read_fmu(controller).feedthrough is True
