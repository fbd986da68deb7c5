"""Claims: aggregation over signals and cases, the comparison as written, figures beside the paper's (cosim/analysis/claims.py)."""
from __future__ import annotations

import pandas as pd

from cosim.analysis.claims import Claim, ClaimSide, evaluate_claims
from cosim.io.results import Result, ResultSet


def _set(**cases: list[float]) -> ResultSet:
    """A result set whose cases have the given max_abs_error per joint (and nothing else)."""
    results = {}
    for name, values in cases.items():
        metrics = pd.DataFrame({"unit": ["deg"] * len(values), "max_abs_error": values},
                               index=pd.Index([f"joint {i + 1}" for i in range(len(values))], name="signal"))
        results[name] = Result(timeseries=pd.DataFrame(), metrics=metrics, metadata={"status": "completed"})
    return ResultSet(scenario="hand-made", results=results)


def test_a_paper_value_without_a_bound_is_compared_as_ours_over_the_papers():
    """figure-ratio-inverted. Ours 3 beside the paper's 2 is x1.5 (README: "shown with the ratio
    ours/paper"); 1 beside 4 is x0.25; bounds give holds/fails, at equality as written."""
    results = _set(a=[3.0, 1.0, 2.0])
    results.metadata["paper"] = {"a": {"joint 1": {"max_abs_error": 2.0}, "joint 2": {"max_abs_error": "~4"},
                                       "joint 3": {"max_abs_error": "<= 2"}}}
    verdicts = results.comparison().set_index("signal")["verdict"].to_dict()
    assert verdicts == {"joint 1": "x1.5", "joint 2": "x0.25", "joint 3": "holds"}


def test_claims_aggregate_and_compare_as_written():
    """claims-max-as-min, claims-mean-as-median, claims-all-as-any, claims-op-strictness.
    Case a has 1, 2, 6 on its three joints (max 6, mean 3, median 2, min 1), case b 2, 2, 2."""
    results = _set(a=[1.0, 2.0, 6.0], b=[2.0, 2.0, 2.0])

    def verdict(lhs, op, rhs, factor=1.0):
        table = evaluate_claims([Claim("", lhs, op, rhs, factor)], results.metrics_by_case())
        return table["verdict"].item()

    a = lambda signal: ClaimSide("a", "max_abs_error", signal)  # noqa: E731
    b = lambda signal: ClaimSide("b", "max_abs_error", signal)  # noqa: E731
    assert verdict(a("max"), ">", 5.0) == "holds"          # max is 6
    assert verdict(a("mean"), ">", 2.5) == "holds"         # mean is 3 (the median, 2, is not)
    assert verdict(a("mean"), "<", 3.5) == "holds"
    assert verdict(a("all"), "<", b("all")) == "fails"     # 1 < 2 only on joint 1
    assert verdict(a("all"), "<", b("all"), 4.0) == "holds"  # 1, 2, 6 < 8 each
    assert verdict(b("all"), "<=", 2.0) == "holds"         # equality satisfies <=
    assert verdict(b("all"), "<", 2.0) == "fails"
    assert verdict(a("joint 3"), ">=", 6.0) == "holds"
