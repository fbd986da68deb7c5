"""The papers' full-length experiments, run as ``robocosim run`` runs them, with every
``[[claims]]`` verdict and our headline numbers asserted as the docs report them.

Where the expectations come from: ``docs/fidelity.md`` (sections "Results (ours beside
the paper's)" of seed 004, "8. Results" and 7.2-7.5 of seed 003, "5.5 Results against
the papers" of seeds 001/000) and README. Nothing here was pasted from a run of the code.
A claim the docs say fails is asserted to fail, so that a change of a verdict -- either
way -- is noticed and has to be written into the docs.

* Each claim's expected verdict carries its basis: ``DOC`` (the docs state it, or state
  numbers that decide it; the quote is beside it) or ``PINNED`` (the docs are silent on
  it: the verdict of the run that checked the docs, kept so a change is noticed; the docs
  should state these, see the report of issue 14). Every claim of a scenario must have an
  entry, so a new claim cannot go unasserted.
* Numbers are asserted two-sided, to the precision the docs print them: within half a
  unit of the last printed digit plus 1 % (e.g. "0.123" allows 0.1212 .. 0.1248).

Backends: the FMU path (what ``robocosim run`` uses) for seeds 004, 003 tables 5-1 to 5-3
and 001. Table 5-5 (the longest, 30 cases at 10 kHz) and seed 000 run natively to keep the
suite within its time budget; FMU == native is tested separately for the models they use
(``test_seed003.py::test_fmu_reproduces_native_on_trajectory_v`` for the self-learning
FLC, the revolute arm and the rule-base text round trip;
``test_seed000_001.py::test_fmu_reproduces_native_with_the_noise_source`` for the
self-tuning controller, the continuum robot and the noise source).

These tests are marked ``slow``: CI runs them (``.ci/run`` runs plain ``pytest``);
``pytest -m "not slow"`` leaves them out locally.
"""
from __future__ import annotations

import math
from decimal import Decimal

import pandas as pd
import pytest

import robocosim
from cosim.study.scenario import load_scenario

pytestmark = pytest.mark.slow

DOC, PINNED = "docs", "pinned (docs silent)"


def printed(ours: float, text: str, what: str = "") -> None:
    """``ours`` equals the number the docs print as ``text``, to its printed precision."""
    value = Decimal(text)
    half_unit = float(Decimal(1).scaleb(value.as_tuple().exponent)) / 2
    tolerance = half_unit + 0.01 * abs(float(value))
    assert abs(ours - float(value)) <= tolerance, f"{what}: ours {ours:.6g}, docs {text} (+-{tolerance:.2g})"


def check_claims(results: robocosim.ResultSet, expected: dict[str, tuple[str, str, str]]) -> None:
    """Every claim of the scenario has the expected verdict; report all mismatches at once."""
    claims = results.claims().set_index("claim")
    assert claims.index.is_unique
    declared = [c.text for c in load_scenario(results.scenario).claims]
    assert set(declared) == set(expected), (
        f"claims without an expected verdict: {sorted(set(declared) - set(expected))}; "
        f"expected verdicts of claims that do not exist: {sorted(set(expected) - set(declared))}")
    assert set(claims.index) == set(declared)  # every case ran, every claim was evaluated
    wrong = [f"{text!r}: ours {claims.at[text, 'verdict']}, expected {verdict} ({basis}: {why}); "
             f"{claims.at[text, 'lhs']} vs {claims.at[text, 'rhs']}"
             for text, (verdict, basis, why) in expected.items() if claims.at[text, "verdict"] != verdict]
    assert not wrong, "\n".join(wrong)


def metric(results: robocosim.ResultSet, case: str, signal: str, name: str) -> float:
    return float(results[case].metrics.at[signal, name])


# -- seed 004 ---------------------------------------------------------------------------------

@pytest.fixture(scope="class")
def seed004(fmu_dir):
    return robocosim.run("seed004_scara", fmu_dir=fmu_dir)


class TestSeed004:
    """``robocosim run seed004_scara`` (FMU): docs/fidelity.md "Results (ours beside the paper's)"."""

    # max |e| per joint in deg, deg, mm, as the docs' table prints them
    MAX_ERROR = {
        "sim1": ("2.5e-4", "2.8e-4", "2.5e-4"),
        "sim2": ("0.091", "0.123", "5.71"),
        "sim3_fl": ("0.189", "0.335", "7.22"),
        "sim3": ("0.108", "0.189", "4.04"),
        "sim3_gamma8e5": ("0.0036", "0.0066", "0.198"),
        "sim3_deg": ("0.0055", "0.0098", "0.0139"),
    }

    def test_max_errors_are_the_documented_ones(self, seed004):
        for case, figures in self.MAX_ERROR.items():
            for joint, text in zip(("joint 1", "joint 2", "joint 3"), figures):
                printed(metric(seed004, case, joint, "max_abs_error"), text, f"{case} {joint}")

    def test_the_papers_figures_hold_or_fail_as_documented(self, seed004):
        """sim1 below 1e-3 holds; sim2's joint 2 above 0.03 holds; sim3 below 1e-2 fails on
        every joint (11x, 19x, 404x); with gamma x 100 it holds for joints 1-2, not joint 3;
        with the adaptation on deg, deg, mm it holds for joints 1-2, joint 3 at 0.0139 mm."""
        verdicts = seed004.comparison().set_index(["case", "signal"])["verdict"].to_dict()
        assert verdicts == {
            ("sim1", "joint 1"): "holds", ("sim1", "joint 2"): "holds", ("sim1", "joint 3"): "holds",
            ("sim2", "joint 2"): "holds",
            ("sim3", "joint 1"): "fails", ("sim3", "joint 2"): "fails", ("sim3", "joint 3"): "fails",
            ("sim3_gamma8e5", "joint 1"): "holds", ("sim3_gamma8e5", "joint 2"): "holds",
            ("sim3_gamma8e5", "joint 3"): "fails",
            ("sim3_deg", "joint 1"): "holds", ("sim3_deg", "joint 2"): "holds", ("sim3_deg", "joint 3"): "fails",
        }
        for joint, factor in zip(("joint 1", "joint 2", "joint 3"), ("11", "19", "404")):
            printed(metric(seed004, "sim3", joint, "max_abs_error") / 1e-2, factor, f"sim3 {joint} / 1e-2")

    def test_claims(self, seed004):
        ratio = seed004["sim3"].metrics["max_abs_error"] / seed004["sim3_fl"].metrics["max_abs_error"]
        for joint, text in zip(ratio.index, ("0.57", "0.57", "0.56")):  # "(ratio of max errors 0.57, 0.57, 0.56)"
            printed(ratio[joint], text, f"sim3 / sim3_fl {joint}")
        check_claims(seed004, {
            "the compensator tracks better than plain FL under the same uncertainty and disturbance (every joint)":
                ("holds", DOC, "the compensator beats plain feedback linearisation ... on every joint"),
            "with the compensator the errors are clearly reduced compared with simulation 2 (every joint)":
                ("fails", DOC, "'clearly reduced compared with simulation 2' do not hold"),
            "model uncertainty degrades feedback linearisation (sim 2 error above sim 1's on every joint)":
                ("holds", DOC, "table: sim2 0.091/0.123/5.71 against sim1 2.5e-4/2.8e-4/2.5e-4"),
        })


# -- seed 003 ---------------------------------------------------------------------------------

def joint_2(results: robocosim.ResultSet, expected: dict[str, tuple[str, str]]) -> None:
    """docs/fidelity.md 8: joint 2, |m| and |max| in degrees, per case."""
    for case, (mean_abs, largest) in expected.items():
        printed(metric(results, case, "joint 2", "mean_abs_error"), mean_abs, f"{case} joint 2 |m|")
        printed(metric(results, case, "joint 2", "max_abs_error"), largest, f"{case} joint 2 max")


def no_saturation(results: robocosim.ResultSet) -> None:
    """"the ±1000 N·m actuator range was never reached in these tables (0 % in every case)"."""
    assert (results.metrics["saturation_pct"] == 0.0).all()


@pytest.fixture(scope="class")
def table5_1(fmu_dir):
    return robocosim.run("seed003_table5_1", fmu_dir=fmu_dir)


class TestSeed003Table51:
    """``robocosim run seed003_table5_1`` (FMU): docs/fidelity.md 7.2 and 8."""

    def test_numbers(self, table5_1):
        joint_2(table5_1, {"r00": ("2.46", "6.51"), "r02": ("1.61", "4.11"), "r05": ("0.82", "2.00"),
                          "r08": ("0.29", "0.70")})
        # 7.2: "r08_5ms joint 1 m = |m| = 0.07°"; with one sample of delay "joint-1 torque total
        # variation 6796 N·m/s against 39 at r = 0.2 (42 at r = 0), peak 155 N·m, and joint 1's
        # |m| (0.17°) exceeds its m (0.04°)"
        printed(metric(table5_1, "r08_5ms", "joint 1", "mean_error"), "0.07", "r08_5ms joint 1 m")
        printed(metric(table5_1, "r08_5ms", "joint 1", "mean_abs_error"), "0.07", "r08_5ms joint 1 |m|")
        printed(metric(table5_1, "r08_5ms_delay", "joint 1", "control_variation"), "6796", "r08 delay TV")
        printed(metric(table5_1, "r02_5ms_delay", "joint 1", "control_variation"), "39", "r02 delay TV")
        printed(metric(table5_1, "r00_5ms_delay", "joint 1", "control_variation"), "42", "r00 delay TV")
        printed(metric(table5_1, "r08_5ms_delay", "joint 1", "control_peak"), "155", "r08 delay peak")
        printed(metric(table5_1, "r08_5ms_delay", "joint 1", "mean_abs_error"), "0.17", "r08 delay |m|")
        printed(metric(table5_1, "r08_5ms_delay", "joint 1", "mean_error"), "0.04", "r08 delay m")
        # 1.7 / 7.1: "largest commanded torque 155 N·m, case r08_5ms_delay joint 1; at most 118 N·m
        # in every other case"
        peaks = table5_1.metrics["control_peak"]
        assert peaks.idxmax() == ("r08_5ms_delay", "joint 1")
        assert peaks.drop(("r08_5ms_delay", "joint 1")).max() <= 118.0 * 1.01
        no_saturation(table5_1)

    def test_claims(self, table5_1):
        monotone = "our errors fall monotonically with r and r = 0.8 is the most accurate"
        at_5ms = "at 5 ms ... without delay the errors still fall monotonically with r and nothing oscillates"
        expected = {}
        for tag in ("[0.1 ms]", "[5 ms controller]", "[5 ms controller, 1-sample delay]"):
            expected.update({
                f"{tag} r = 0.0: the maximum position error is large (above r = 0.2's, every joint)":
                    ("holds", DOC, "the maximum error is largest at r = 0 (holds)") if tag != "[5 ms controller, 1-sample delay]"
                    else ("holds", PINNED, "not stated with the delay"),
                f"{tag} r = 0.0: the maximum position error is large (above r = 0.5's, every joint)":
                    ("holds", DOC, monotone) if tag != "[5 ms controller, 1-sample delay]"
                    else ("holds", PINNED, "not stated with the delay"),
                f"{tag} r = 0.8: the mean absolute error is larger than at r = 0.2 (every joint)":
                    ("fails", DOC, monotone + "; with the delay 'still without the larger |m|'"),
                f"{tag} r = 0.8: the mean absolute error is larger than at r = 0.5 (every joint)":
                    ("fails", DOC, monotone + "; with the delay 'still without the larger |m|'"),
                f"{tag} r = 0.8: the error oscillates around zero (|m| > 1.5 m, every joint; thesis ratios 5.2, 1.56, 7.3)":
                    ("fails", DOC, "at 0.1 ms 'r only scales the gain'; " + at_5ms + " (r08_5ms joint 1 m = |m|)")
                    if tag != "[5 ms controller, 1-sample delay]"
                    else ("fails", PINNED, "docs give joint 1 only (|m| 0.17 > 1.5 x m 0.04)"),
                f"{tag} control smooth at r = 0.0: total variation below r = 0.8's (every joint)":
                    ("fails", PINNED, "not stated") if tag != "[5 ms controller, 1-sample delay]"
                    else ("holds", PINNED, "docs give joint 1 only: 42 against 6796"),
                f"{tag} control smooth at r = 0.2: total variation below r = 0.8's (every joint)":
                    ("fails", DOC, "r = 0.8 ... with control that is no rougher") if tag == "[0.1 ms]"
                    else ("fails", PINNED, "not stated") if tag == "[5 ms controller]"
                    else ("holds", PINNED, "docs give joint 1 only: 39 against 6796"),
                f"{tag} control smooth at r = 0.2: total variation below r = 0.5's (largest joint)":
                    ("fails", PINNED, "not stated") if tag != "[5 ms controller, 1-sample delay]"
                    else ("holds", PINNED, "not stated"),
                f"{tag} control small at r = 0.0 and 0.2: peak |U| of r = 0.2 not above r = 0.8's (largest joint)":
                    ("fails", PINNED, "not stated") if tag != "[5 ms controller, 1-sample delay]"
                    else ("holds", DOC, "peak 155 N·m at r = 0.8, at most 118 N·m in every other case"),
                f"{tag} r = 0.2 is the choice: its largest |m| below r = 0.8's and its largest max error below r = 0.0's (1 of 2)":
                    ("fails", DOC, "r = 0.2 the best trade-off: does not hold; " + monotone),
                f"{tag} r = 0.2 is the choice: its largest |m| below r = 0.8's and its largest max error below r = 0.0's (2 of 2)":
                    ("holds", DOC, "the maximum error is largest at r = 0") if tag != "[5 ms controller, 1-sample delay]"
                    else ("holds", PINNED, "not stated with the delay"),
            })
        check_claims(table5_1, expected)


@pytest.fixture(scope="class")
def table5_2(fmu_dir):
    return robocosim.run("seed003_table5_2", fmu_dir=fmu_dir)


class TestSeed003Table52:
    """``robocosim run seed003_table5_2`` (FMU): docs/fidelity.md 7.3 and 8."""

    def test_numbers(self, table5_2):
        joint_2(table5_2, {"basic_10kg": ("1.61", "4.11"), "basic_20kg": ("4.58", "10.40"),
                          "sl_10kg": ("0.44", "1.57"), "sl_20kg": ("0.80", "2.47")})
        # 7.3: "the slow rate gives gains of the thesis' size (4.58 → 3.48°)"
        printed(metric(table5_2, "sl_20kg_slow", "joint 2", "mean_abs_error"), "3.48", "sl_20kg_slow joint 2 |m|")
        no_saturation(table5_2)

    def test_claims(self, table5_2):
        expected = {
            "20 kg: the basic FLC performs worse than with 10 kg (largest |m|)":
                ("holds", PINNED, "docs give joint 2 only: 4.58 against 1.61"),
        }
        for rate, case in (("[learn_rate 0.02]", ""), ("[learn_rate 0.002]", "_slow")):
            fast = case == ""
            expected.update({
                f"{rate} 20 kg: the self-learning FLC is at least as good as the basic FLC (|m|, every joint, 5 % tolerance)":
                    ("holds", DOC, "self-learning at least as good as basic with 20 kg: holds") if fast
                    else ("holds", PINNED, "docs give joint 2 only: 3.48 against 4.58"),
                f"{rate} 20 kg: the self-learning FLC is at least as good as the basic FLC (max error, every joint, 5 % tolerance)":
                    ("holds", DOC, "self-learning at least as good as basic with 20 kg: holds") if fast
                    else ("holds", PINNED, "not stated"),
                f"{rate} 10 kg: the self-learning FLC is slightly better than (at least as good as) the basic FLC (|m|, every joint, 5 % tolerance)":
                    ("holds", PINNED, "docs give joint 2 only" + (": 0.44 against 1.61" if fast else "")),
                f"{rate} 10 kg: the self-learning FLC is slightly better than (at least as good as) the basic FLC (max error, every joint, 5 % tolerance)":
                    ("holds", PINNED, "docs give joint 2 only" + (": 1.57 against 4.11" if fast else "")),
                f"{rate} 20 kg: the self-learning FLC obviously gives the better results (largest |m| at most 90 % of the basic FLC's)":
                    ("holds", PINNED, "docs give joint 2 only: " + ("0.80" if fast else "3.48") + " against 4.58"),
                f"{rate} 20 kg: the self-learning FLC performs worse than with 10 kg (largest |m|)":
                    ("holds", PINNED, "docs give joint 2 only" + (": 0.80 against 0.44" if fast else "")),
            })
        check_claims(table5_2, expected)


@pytest.fixture(scope="class")
def table5_3(fmu_dir):
    return robocosim.run("seed003_table5_3", fmu_dir=fmu_dir)


class TestSeed003Table53:
    """``robocosim run seed003_table5_3`` (FMU): docs/fidelity.md 7.4 and 8."""

    def test_numbers(self, table5_3):
        joint_2(table5_3, {"basic_T1": ("14.08", "26.46"), "basic_T3": ("1.20", "2.83"),
                          "sl_T1": ("1.93", "6.60"), "sl_T3": ("0.46", "1.45")})
        # 8: "joint 2 max 26.5 -> 6.6 deg, ratio 0.25"; "'Not clearly better at T = 3 s' fails (ratio 0.51)"
        printed(metric(table5_3, "sl_T1", "joint 2", "max_abs_error") / metric(table5_3, "basic_T1", "joint 2", "max_abs_error"),
                "0.25", "sl_T1 / basic_T1 joint 2 max")
        largest = {case: table5_3[case].metrics["max_abs_error"].max() for case in ("sl_T3", "basic_T3")}
        printed(largest["sl_T3"] / largest["basic_T3"], "0.51", "sl_T3 / basic_T3 largest max")
        # 8: "our basic FLC reaches its output bound (about 118 N·m) on joint 2"
        printed(metric(table5_3, "basic_T1", "joint 2", "control_peak"), "118", "basic_T1 joint 2 peak")
        no_saturation(table5_3)

    def test_claims(self, table5_3):
        expected = {
            "the basic FLC is worse at T = 1 s than at T = 3 s (largest |m|)":
                ("holds", PINNED, "docs give joint 2 only: 14.08 against 1.20"),
        }
        for rate, fast in (("[learn_rate 0.02]", True), ("[learn_rate 0.002]", False)):
            expected.update({
                f"{rate} T = 1 s: the self-learning FLC is clearly better on joint 2: max error at most half the basic FLC's (thesis 8.71 -> 2.62 deg)":
                    ("holds", DOC, "self-learning clearly better on V at T = 1 s: holds in ratio") if fast
                    else ("fails", PINNED, "the slow rate is not reported for table 5-3"),
                f"{rate} T = 1 s: the self-learning FLC shows much better performance (|m| below the basic FLC's, every joint)":
                    ("holds", PINNED, "docs give joint 2 only" + (": 1.93 against 14.08" if fast else "")),
                f"{rate} T = 3 s: the self-learning FLC is not clearly better (its largest max error at least 90 % of the basic FLC's)":
                    ("fails", DOC, "'Not clearly better at T = 3 s' fails (ratio 0.51)") if fast
                    else ("fails", PINNED, "the slow rate is not reported for table 5-3"),
                f"{rate} T = 3 s: the self-learning FLC's control action is prone to oscillate (total variation above the basic FLC's, largest joint)":
                    ("holds" if fast else "fails", PINNED, "not stated"),
            })
        check_claims(table5_3, expected)


@pytest.fixture(scope="class")
def table5_5():
    return robocosim.run("seed003_table5_5", backend="native")


class TestSeed003Table55:
    """``robocosim run seed003_table5_5`` (native, see the module docstring): docs/fidelity.md 7.5 and 8."""

    def test_numbers(self, table5_5):
        joint_2(table5_5, {
            "zr_run1": ("12.14", "20.68"), "zr_run3": ("0.74", "1.09"), "zr_run5": ("0.74", "1.09"),
            "pz_run1": ("0.54", "1.60"), "pz_run3": ("0.31", "0.75"), "pz_run5": ("0.31", "0.75"),
            "pe_run1": ("0.42", "1.09"), "pe_run3": ("0.42", "1.09"), "pe_run5": ("0.42", "1.09"),
            "zr_run1_slow": ("84.0", "144.9"), "zr_run3_slow": ("18.0", "24.9"), "zr_run5_slow": ("4.54", "10.65"),
        })
        largest_max = table5_5.metrics["max_abs_error"].groupby(level="case").max()
        largest_mean = table5_5.metrics["mean_abs_error"].groupby(level="case").max()
        # 7.5: "run 3 largest max 1.09° and 0.91° against PE's 1.09°"; "PZ 81.8 → 10.7 → 2.0°";
        # "PZ still improves strongly from run 4 to run 5 (8.09 → 2.04°)"; 8: "PE gives the best
        # first run: holds (largest |m| 0.42 against 12.1 and 0.66 deg)"
        for case, text in (("zr_run3", "1.09"), ("pz_run3", "0.91"), ("pe_run3", "1.09"), ("pz_run1_slow", "81.8"),
                           ("pz_run3_slow", "10.7"), ("pz_run5_slow", "2.0"), ("pz_run4_slow", "8.09"),
                           ("pz_run5_slow", "2.04"), ("zr_run1_slow", "144.9"), ("zr_run3_slow", "24.9"),
                           ("zr_run5_slow", "10.7")):
            printed(largest_max[case], text, f"{case} largest max")
        for case, text in (("pe_run1", "0.42"), ("zr_run1", "12.1"), ("pz_run1", "0.66")):
            printed(largest_mean[case], text, f"{case} largest |m|")
        # 7.5: at the default rate "runs 3–5 are identical"; "PE never learns with either rate ...
        # its five runs are identical"
        same = dict(check_exact=False, rtol=1e-6, atol=1e-9)
        for prefix in ("zr_run", "pz_run", "pe_run"):
            for run in (4, 5):
                pd.testing.assert_frame_equal(table5_5[f"{prefix}{run}"].metrics, table5_5[f"{prefix}3"].metrics, **same)
        for run in range(1, 6):
            pd.testing.assert_frame_equal(table5_5[f"pe_run{run}_slow"].metrics, table5_5["pe_run1"].metrics, **same)
        no_saturation(table5_5)

    def test_claims(self, table5_5):
        expected = {}
        for rate, fast in (("[learn_rate 0.02]", True), ("[learn_rate 0.002]", False)):
            for name in ("ZR", "PZ"):
                expected.update({
                    f"{rate} the initial rule base x = PE gives the best first run (largest |m| below x = {name}'s)":
                        ("holds", DOC, "PE gives the best first run: holds (largest |m| 0.42 against 12.1 and 0.66)")
                        if fast or name == "ZR" else ("holds", PINNED, "PZ's slow run 1 |m| is not stated"),
                    f"{rate} the initial rule base x = PE gives the best first run (largest max error below x = {name}'s)":
                        ("holds", DOC, "PE's first run is the best (reproduced)" if fast
                         else "PE 1.09 in every run against ZR 144.9, PZ 81.8"),
                    f"{rate} x = {name} gives very poor performance in the first three runs (run 3's largest max error above 1.5 x PE's; thesis 2.3 x, 1.9 x)":
                        ("fails", DOC, "ZR/PZ are not 'very poor in the first three runs' (1.09 and 0.91 against 1.09)")
                        if fast else ("holds", DOC, "run 3: ZR 24.9, PZ 10.7 against PE 1.09"),
                    f"{rate} learning improves x = {name} from run 1 to run 5 (largest max error)":
                        ("holds", DOC, "ZR 20.68 -> 1.09, PZ 1.60 -> 0.91" if fast
                         else "ZR 144.9 -> 10.7, PZ 81.8 -> 2.0"),
                })
            expected.update({
                f"{rate} x = ZR: after about five runs the performance ceases to improve (run 5's largest max error at least 80 % of run 4's)":
                    ("holds", DOC, "holds trivially at the default learning rate") if fast
                    else ("holds", PINNED, "run 4 of the slow ZR chain is not stated"),
                f"{rate} x = PZ: after about five runs the performance ceases to improve (run 5's largest max error at least 80 % of run 4's)":
                    ("holds", DOC, "holds trivially at the default learning rate") if fast
                    else ("fails", DOC, "PZ still improves strongly from run 4 to run 5 (8.09 → 2.04°)"),
                f"{rate} x = PE: after about five runs the performance ceases to improve (run 5's largest max error at least 80 % of run 4's)":
                    ("holds", DOC, "PE never learns with either rate ... its five runs are identical"),
            })
        check_claims(table5_5, expected)


# -- seeds 001 and 000 ---------------------------------------------------------------------------

COORDINATES = ("s1", "s2", "s3", "th1", "th2", "th3")
STEP = {"s1": 30.0, "s2": 30.0, "s3": 30.0, "th1": math.degrees(0.3), "th2": math.degrees(0.3), "th3": math.degrees(0.3)}


def spread(results: robocosim.ResultSet, case: str, name: str, low: str, high: str) -> None:
    """The docs' range "low-high" of a figure over the six coordinates."""
    values = results[case].metrics.loc[list(COORDINATES), name]
    printed(float(values.min()), low, f"{case} smallest {name}")
    printed(float(values.max()), high, f"{case} largest {name}")


@pytest.fixture(scope="class")
def seed001(fmu_dir):
    return robocosim.run("seed001_continuum", fmu_dir=fmu_dir)


class TestSeed001:
    """``robocosim run seed001_continuum`` (FMU): docs/fidelity.md 5.5 (seed 23341)."""

    def test_numbers(self, seed001):
        overshoot = lambda case, signal: metric(seed001, case, signal, "overshoot_pct")  # noqa: E731
        # "exact model: overshoot BSC 0 (4e-6 %), FBSC 0, robust 0"
        printed(seed001["bsc"].metrics["overshoot_pct"].max(), "4e-6", "bsc largest overshoot")
        assert seed001["fbsc"].metrics["overshoot_pct"].max() < 1e-5
        assert seed001["rbsc"].metrics["overshoot_pct"].max() < 1e-5
        # "1 % model: BSC 2.40 % (s1) / 0.41 % (th1), FBSC 0.51 % / 0.088 %"
        for case, s1, th1 in (("bsc_unc", "2.40", "0.41"), ("fbsc_unc", "0.51", "0.088")):
            printed(overshoot(case, "s1"), s1, f"{case} s1")
            printed(overshoot(case, "th1"), th1, f"{case} th1")
        # "rise time: BSC 0.490-0.503 s, FBSC 0.488-0.500 s (exact model, undisturbed)"
        spread(seed001, "bsc", "rise_time_s", "0.490", "0.503")
        spread(seed001, "fbsc", "rise_time_s", "0.488", "0.500")
        # "40 %: overshoot BSC 18.9-86.0 %, FBSC 7.9-66.9 %, robust 25.8-106 %"
        spread(seed001, "bsc_noise", "overshoot_pct", "18.9", "86.0")
        spread(seed001, "fbsc_noise", "overshoot_pct", "7.9", "66.9")
        spread(seed001, "rbsc_noise", "overshoot_pct", "25.8", "106")
        # "under the 40 % noise the per-coordinate rise times scatter 0.30-0.76 s"
        rises = pd.concat([seed001[c].metrics["rise_time_s"] for c in ("bsc_noise", "fbsc_noise", "rbsc_noise")])
        printed(float(rises.min()), "0.30", "smallest rise time under 40 % noise")
        printed(float(rises.max()), "0.76", "largest rise time under 40 % noise")
        # "Weak noise: BSC 1.29-5.69 %, FBSC 0.34-1.75 %, robust 0.21-1.47 %"
        spread(seed001, "bsc_weak", "overshoot_pct", "1.29", "5.69")
        spread(seed001, "fbsc_weak", "overshoot_pct", "0.34", "1.75")
        spread(seed001, "rbsc_weak", "overshoot_pct", "0.21", "1.47")

    def test_claims(self, seed001):
        check_claims(seed001, {
            "[exact model] undisturbed: BSC overshoots (1.6 %; present = above a tenth of that)":
                ("fails", DOC, "the 'BSC overshoots' claim fails"),
            "[exact model] undisturbed: FBSC's overshoot is lower than BSC's (1.4 % vs 1.6 %)":
                ("holds", DOC, "'FBSC below BSC' only holds numerically"),
            "[1 % model] undisturbed: BSC overshoots (1.6 %; present = above a tenth of that)":
                ("holds", DOC, "BSC 2.40 %"),
            "[1 % model] undisturbed: FBSC's overshoot is lower than BSC's (1.4 % vs 1.6 %)":
                ("holds", DOC, "ordering holds"),
            "[40 % noise] disturbed: FBSC's overshoot is lower than BSC's (1.6 % vs 3 %)":
                ("holds", DOC, "ordering holds (all five seeds)"),
            "[40 % noise] the disturbance raises BSC's overshoot (3 % disturbed vs 1.6 % undisturbed)":
                ("holds", DOC, "BSC 18.9-86.0 % against 4e-6 %"),
            "[40 % noise] about the same rise time: FBSC's mean rise time at least 90 % of BSC's (0.5 s vs 0.49 s)":
                ("holds", PINNED, "only the scatter 0.30-0.76 s is stated"),
            "[40 % noise] about the same rise time: FBSC's mean rise time at most 110 % of BSC's (0.5 s vs 0.49 s)":
                ("holds", PINNED, "only the scatter 0.30-0.76 s is stated"),
            "[weak noise, sensitivity] disturbed: FBSC's overshoot is lower than BSC's (1.6 % vs 3 %)":
                ("holds", DOC, "BSC up to 5.69 %, FBSC up to 1.75 %"),
            "[weak noise, sensitivity] the disturbance raises BSC's overshoot (3 % vs 1.6 %)":
                ("holds", DOC, "BSC 1.29-5.69 % against 4e-6 %"),
            "[weak noise, sensitivity] about the same rise time: FBSC's mean rise time at least 90 % of BSC's":
                ("holds", PINNED, "not stated"),
            "[weak noise, sensitivity] about the same rise time: FBSC's mean rise time at most 110 % of BSC's":
                ("holds", PINNED, "not stated"),
        })


@pytest.fixture(scope="class")
def seed000():
    return robocosim.run("seed000_continuum", backend="native")


class TestSeed000:
    """``robocosim run seed000_continuum`` (native, see the module docstring): docs/fidelity.md 5.5."""

    def test_numbers(self, seed000):
        # "1 % model: BSC overshoot 2.40 % (s1), 0.41 % (th1)"
        printed(metric(seed000, "bsc_unc", "s1", "overshoot_pct"), "2.40", "bsc_unc s1 overshoot")
        printed(metric(seed000, "bsc_unc", "th1", "overshoot_pct"), "0.41", "bsc_unc th1 overshoot")
        # "steady-state error -2.40, 1.39, 8.28 % (s1-s3), -0.41, 2.42, 10.8 % (th1-th3) of the step"
        for signal, text in zip(COORDINATES, ("-2.40", "1.39", "8.28", "-0.41", "2.42", "10.8")):
            ours = 100.0 * metric(seed000, "bsc_unc", signal, "steady_state_error") / STEP[signal]
            printed(ours, text, f"bsc_unc {signal} steady-state error (% of the step)")
        # "the proposed controller: |error| <= 0.13 % of the step at t = 4-6 s"
        worst = max(abs(metric(seed000, "st_unc", s, "steady_state_error")) / STEP[s] for s in COORDINATES)
        printed(100.0 * worst, "0.13", "st_unc largest steady-state error (% of the step)")
        # "the proposed controller is faster, not slower: mean 0.451 vs 0.496 s (exact), 0.486 vs 0.530 s"
        for case, text in (("st", "0.451"), ("bsc", "0.496"), ("st_unc", "0.486"), ("bsc_unc", "0.530")):
            printed(float(seed000[case].metrics["rise_time_s"].mean()), text, f"{case} mean rise time")
        assert math.isnan(metric(seed000, "bsc_unc", "th3", "rise_time_s"))  # "BSC's th3 never reaches 90 %"
        # "40 % noise, seed 23341: BSC's std is larger on s2, th1, th2, th3 and smaller on s1, s3
        # (ratios 0.92, 1.03, 0.87, 1.02, 1.17, 1.36)"
        ratio = seed000["bsc_unc_noise"].metrics["steady_state_std"] / seed000["st_unc_noise"].metrics["steady_state_std"]
        for signal, text in zip(COORDINATES, ("0.92", "1.03", "0.87", "1.02", "1.17", "1.36")):
            printed(float(ratio[signal]), text, f"{signal} std ratio BSC / proposed")

    def test_claims(self, seed000):
        expected = {
            "[exact model] the proposed controller has the longer rise time (mean over the coordinates)":
                ("fails", DOC, "the proposed controller is faster, not slower: mean 0.451 vs 0.496 s (exact)"),
            "[1 % model] the proposed controller has the longer rise time (mean over the coordinates that reach 90 %)":
                ("fails", DOC, "0.486 vs 0.530 s (1 % model): fails"),
            "[1 % model, 40 % noise] BSC fluctuates more than the proposed controller (std about the final value, every coordinate)":
                ("fails", DOC, "fails on 'every coordinate'"),
            "[1 % model, weak noise, sensitivity] BSC fluctuates more than the proposed controller (every coordinate)":
                ("fails", DOC, "Weak noise: larger on only 1-4 of 6 ...: fails"),
        }
        for signal, bound in zip(COORDINATES, ("0.15 mm",) * 3 + ("0.08594 deg",) * 3):
            for side in ("below +", "above -"):
                expected[f"[1 % model] the proposed controller removes the steady-state error: {signal} error {side}{bound}"] = (
                    "holds", DOC, "all twelve bounds hold")
        check_claims(seed000, expected)
