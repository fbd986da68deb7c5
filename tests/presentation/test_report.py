"""``robocosim reproduce`` and ``robocosim report``: every paper scenario, claim and figure in
one self-contained HTML page, with the verdicts ``robocosim run`` prints.

The expected verdicts come from outside the report's code: ``robocosim show`` of the same
result directories (the text ``robocosim run`` prints, parsed here), a separate ``robocosim
run`` of one scenario, and -- at full length (slow) -- the verdicts ``tests/papers/test_papers.py``
asserts. The expected numbers of rows come from the scenario files, counted here.
"""
from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import lxml.html
import numpy
import pytest

from cosim.analysis.claims import Claim
from cosim.cli import main
from cosim.core.errors import ConfigurationError
from cosim.io.results import PaperFigure, load_result
from cosim.presentation.papers import papers
from cosim.presentation.report import FIDELITY_DOC, fidelity_sections, slug
from cosim.study.reproduce import paper_scenarios
from cosim.study.scenario import load_scenario, scenario_from_dict, scenario_path

SHORT = 0.05  # s: every case runs, the controllers act, nothing of the papers' lengths


def expected_rows(name: str) -> tuple[int, int]:
    """(claims, figures) of a scenario file, a ``"*"`` figure counted once per tracked signal."""
    scenario = load_scenario(name)
    labels = scenario.labels
    figures = sum(len(by_metric) * (len(labels) if key == "*" else 1)
                  for case in scenario.cases.values() for key, by_metric in case.paper.items())
    return len(scenario.claims), figures


def printed_verdicts(text: str) -> tuple[dict[str, str], dict[tuple[str, str], list[str]]]:
    """From the text ``robocosim run``/``show`` prints: claim -> verdict, and per (case, signal)
    the verdicts of the paper's figures in its row (``0.2 [< 1e-2 fails]`` -> fails, ``0.5 [1.03]``
    -> value, ``- [1.03]`` or a bound without a verdict -> n/a), sorted."""
    claims = {m.group(2): m.group(1) for m in re.finditer(r"^  \[(holds|fails)\] (.*)$", text, flags=re.M)}
    figures: dict[tuple[str, str], list[str]] = {}
    case = None
    for line in text.splitlines():
        header = re.match(r"^\[([A-Za-z0-9_.+-]+)\] ", line)
        if header:
            case = header.group(1)
            continue
        if case is None or not line.strip() or line.startswith(("signal", "claims of", "  ")):
            continue
        cells = re.findall(r"(\S+) \[([^\]]*)\]", line)  # "ours [paper verdict]"
        if not cells or line.lstrip().startswith("unit"):
            continue
        signal = re.split(r"\s{2,}", line.strip())[0]
        verdicts = []
        for ours, cell in cells:
            words = cell.split()
            if words[-1] in ("holds", "fails"):
                verdicts.append(words[-1])
            elif ours == "-" or words[0] in ("<", "<=", ">", ">="):
                verdicts.append("n/a")  # ours is not a number (a bound without a verdict: the same)
            else:
                verdicts.append("value")
        figures[(case, signal)] = sorted(verdicts)
    return claims, figures


def html_rows(document, scenario: str) -> tuple[dict[str, str], dict[tuple[str, str], list[str]], int, int]:
    rows = document.xpath(f'//table[@id="claims"]//tr[contains(@class, "row")][@data-scenario="{scenario}"]')
    claims = {r.xpath('string(.//span[@class="t"])'): r.get("data-verdict") for r in rows
              if r.get("data-kind") == "claim"}
    figures: dict[tuple[str, str], list[str]] = {}
    for r in rows:
        if r.get("data-kind") == "figure":
            figures.setdefault((r.get("data-case"), r.get("data-signal")), []).append(r.get("data-verdict"))
    n_claims = sum(r.get("data-kind") == "claim" for r in rows)
    return claims, {k: sorted(v) for k, v in figures.items()}, n_claims, len(rows) - n_claims


def show(path: Path, capsys) -> str:
    capsys.readouterr()
    assert main(["show", str(path)]) == 0
    return capsys.readouterr().out


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, fmu_dir):
    out = tmp_path_factory.mktemp("reproduce") / "results"
    code = main(["reproduce", "--stop-time", str(SHORT), "--workers", "2", "--out", str(out),
                 "--fmu-dir", str(fmu_dir), "--quiet"])
    return code, out


def test_reproduce_saves_every_case_of_every_paper_scenario(short_run):
    code, out = short_run
    assert code == 0
    assert paper_scenarios() == sorted(p.stem for p in scenario_path("seed004_scara").parent.glob("seed*.toml"))
    for name in paper_scenarios():
        results = load_result(out / name)
        assert results.scenario == name
        assert list(results) == list(load_scenario(name).cases)  # carried-from cases too, in file order
        assert results.completed
        assert {r.metadata["stop_time"] for r in results.results.values()} == {SHORT}
    info = json.loads((out / "reproduce.json").read_text())
    assert info["workers"] == 2 and info["stop_time"] == SHORT and info["wall_time_s"] > 0
    chains = {t["key"]: t["cases"] for t in info["tasks"]}
    # a chain of learning runs is one task, run in order
    assert chains["seed003_table5_5/zr_run5"] == [f"zr_run{i}" for i in range(1, 6)]
    assert sorted(c for cases in chains.values() for c in cases) == sorted(
        f"{n}/{c}".split("/")[1] for n in paper_scenarios() for c in load_scenario(n).cases)


def test_report_is_one_self_contained_page(short_run):
    _, out = short_run
    page = (out / "report.html").read_text(encoding="utf-8")
    document = lxml.html.document_fromstring(page)
    images = document.xpath("//img")
    assert images and all(img.get("src").startswith("data:image/png;base64,") for img in images)
    assert not document.xpath("//script[@src] | //link[@href] | //iframe | //object")
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)
    ids = set(document.xpath("//@id"))
    links = document.xpath('//a[starts-with(@href, "#")]/@href')
    assert links and all(link[1:] in ids for link in links)
    for paper in papers():
        assert f"paper-{paper.name}" in ids
    # the environment: one row per case with its wall time, and the versions
    cases = sum(len(load_scenario(n).cases) for n in paper_scenarios())
    environment = document.xpath('//h2[@id="environment"]/following-sibling::table[contains(@class, "small")][1]//tbody/tr')
    assert len(environment) == cases
    versions = dict(tuple(tr.xpath("./td/text()")) for tr in
                    document.xpath('//h3[text()="Versions"]/following-sibling::table[1]//tbody/tr'))
    assert versions["numpy"] == numpy.__version__


def test_the_claims_table_has_one_row_per_claim_and_figure_with_the_printed_verdicts(short_run, capsys):
    _, out = short_run
    document = lxml.html.parse(str(out / "report.html")).getroot()
    total = 0
    for name in paper_scenarios():
        n_claims, n_figures = expected_rows(name)
        claims, figures, html_claims, html_figures = html_rows(document, name)
        assert (html_claims, html_figures) == (n_claims, n_figures), name
        printed_claims, printed_figures = printed_verdicts(show(out / name, capsys))
        assert claims == printed_claims, name
        # show prints the reported cases (report = false cases are run but not printed)
        reported = {c for c, case in load_scenario(name).cases.items() if case.report}
        assert {k: v for k, v in figures.items() if k[0] in reported} == printed_figures, name
        total += n_claims + n_figures
    assert len(document.xpath('//table[@id="claims"]//tr[contains(@class, "row")]')) == total
    assert total > 600  # 700-odd claims and figures over the four papers


def test_reproduce_gives_what_run_prints(short_run, tmp_path, fmu_dir, capsys):
    _, out = short_run
    capsys.readouterr()
    assert main(["run", "seed004_scara", "--stop-time", str(SHORT), "--out", str(tmp_path / "run"),
                 "--fmu-dir", str(fmu_dir), "--quiet"]) == 0
    ran = capsys.readouterr().out
    assert printed_verdicts(ran) == printed_verdicts(show(out / "seed004_scara", capsys))
    assert printed_verdicts(ran)[1]  # figures were compared, not two empty tables
    reproduced, separate = load_result(out / "seed004_scara"), load_result(tmp_path / "run")
    for case in separate:
        assert reproduced[case].metrics.equals(separate[case].metrics), case


def test_thesis_tables_in_the_thesis_layout(short_run):
    _, out = short_run
    document = lxml.html.parse(str(out / "report.html")).getroot()
    blocks = document.xpath('//table[@class="thesis-block"]')
    reported = [c for n in paper_scenarios() if n.startswith("seed003")
                for c, case in load_scenario(n).cases.items() if case.report]
    assert sorted(b.get("data-case") for b in blocks) == sorted(reported)
    block = next(b for b in blocks if b.get("data-case") == "r00")
    rows = block.xpath("./tbody/tr")
    assert [r.xpath("string(./th)") for r in rows] == ["joint 1", "joint 2", "joint 3"]
    cells = [td.text_content() for td in rows[0].xpath("./td")]
    assert cells[0::2] == ["1.03", "1.03", "1.08", "2.05"]  # the thesis' m, |m|, sigma, max of joint 1, r = 0
    ours = load_result(out / "seed003_table5_1")["r00"].metrics.loc["joint 1"]
    assert cells[1] == f"{ours['mean_error']:.4g}"


def test_report_of_results_on_disk(short_run, tmp_path, capsys):
    _, out = short_run
    page = tmp_path / "two.html"
    assert main(["report", str(out / "seed004_scara"), str(out / "seed001_continuum"), "-o", str(page)]) == 0
    document = lxml.html.parse(str(page)).getroot()
    rows = document.xpath('//table[@id="claims"]//tr[contains(@class, "row")]')
    assert {r.get("data-scenario") for r in rows} == {"seed004_scara", "seed001_continuum"}
    assert len(rows) == sum(sum(expected_rows(n)) for n in ("seed004_scara", "seed001_continuum"))
    # the whole reproduce directory, with the run's facts from reproduce.json
    assert main(["report", str(out), "-o", str(tmp_path / "all.html")]) == 0
    assert "worker processes" in (tmp_path / "all.html").read_text()
    capsys.readouterr()
    assert main(["report", str(tmp_path), "-o", str(tmp_path / "x.html")]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "holds no robocosim result set" in error[0]


def test_bad_inputs_of_reproduce_fail_before_running(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    for args, message in ((["--out", str(tmp_path / "file")], "is not a directory"),
                          (["no_such_scenario", "--out", str(tmp_path / "o")], "unknown scenario"),
                          (["seed004_scara", "seed004_scara", "--out", str(tmp_path / "o")], "given twice")):
        capsys.readouterr()
        assert main(["reproduce", *args, "--quiet"]) == 2
        error = capsys.readouterr().err.strip().splitlines()
        assert len(error) == 1 and message in error[0], error
    assert not (tmp_path / "o").exists()


# -- the notes behind the report ---------------------------------------------------------------

def test_every_fidelity_anchor_of_the_scenarios_and_papers_exists():
    anchors = {s["anchor"] for s in fidelity_sections(FIDELITY_DOC)}
    cited = [p.fidelity for p in papers()]
    for name in paper_scenarios():
        scenario = load_scenario(name)
        cited += [c.fidelity for c in scenario.claims]
        cited += [PaperFigure.parse(raw).fidelity for case in scenario.cases.values()
                  for by_metric in case.paper.values() for raw in by_metric.values()]
    cited = [c for c in cited if c]
    assert len(cited) > 100
    missing = sorted({c for c in cited if c.lstrip("#") not in anchors})
    assert not missing, missing


def test_slug_gives_the_anchors_the_docs_link_to():
    text = FIDELITY_DOC.read_text(encoding="utf-8")
    anchors = {s["anchor"] for s in fidelity_sections(FIDELITY_DOC)}
    own_links = re.findall(r"\]\(#([^)]+)\)", text)
    assert len(own_links) >= 6 and set(own_links) <= anchors
    assert slug("Seed 004: SCARA, feedback linearisation") == "seed-004-scara-feedback-linearisation"


def test_papers_layout_names_real_cases_and_every_seed_scenario():
    listed = [s for p in papers() for s in p.scenarios]
    assert sorted(listed) == paper_scenarios()
    for paper in papers():
        for spec in paper.figures + paper.tables:
            scenario = load_scenario(spec.scenario)
            for case in getattr(spec, "cases", ()):
                assert case in scenario.cases, (paper.name, case)


def test_notes_of_claims_and_figures_round_trip_and_are_checked():
    data = tomllib.loads(scenario_path("seed004_scara").read_text())
    scenario = scenario_from_dict(data, "seed004.toml")
    claim = scenario.claims[1]
    assert claim.where and claim.reason and claim.fidelity
    assert Claim.from_dict(claim.as_dict()) == claim
    figure = PaperFigure.parse(scenario.cases["sim3"].paper["*"]["max_abs_error"])
    assert (figure.op, figure.value, figure.text) == ("<", 1e-2, "< 1e-2")
    assert figure.reason and figure.fidelity.startswith("#") and figure.verdict(0.5) == "fails"
    assert scenario.cases["sim1"].where == "sec. 5, simulation 1, fig. 4"
    data["cases"]["sim1"]["paper"]["*"]["max_abs_error"] = {"value": "< 1e-3", "wher": "fig. 4"}
    with pytest.raises(ConfigurationError, match=r"unknown key 'wher' \(did you mean 'where'\?\)"):
        scenario_from_dict(data, "seed004.toml")
    data["cases"]["sim1"]["paper"]["*"]["max_abs_error"] = {"value": "about 1e-3"}
    with pytest.raises(ConfigurationError, match="is not a number or a bound"):
        scenario_from_dict(data, "seed004.toml")


# -- full length: the verdicts tests/papers/test_papers.py asserts ---------------------------------------

@pytest.mark.slow
def test_full_reproduce_has_the_verdicts_the_papers_tests_assert(tmp_path_factory, fmu_dir):
    """``robocosim reproduce`` at the papers' lengths: each scenario's saved results pass the
    claim and figure checks of tests/papers/test_papers.py, and the page shows those verdicts."""
    from papers import test_papers as papers_tests

    out = tmp_path_factory.mktemp("full") / "results"
    assert main(["reproduce", "--workers", "2", "--out", str(out), "--fmu-dir", str(fmu_dir), "--quiet"]) == 0
    results = {name: load_result(out / name) for name in paper_scenarios()}
    papers_tests.TestSeed004().test_claims(results["seed004_scara"])
    papers_tests.TestSeed004().test_the_papers_figures_hold_or_fail_as_documented(results["seed004_scara"])
    papers_tests.TestSeed003Table51().test_claims(results["seed003_table5_1"])
    papers_tests.TestSeed003Table52().test_claims(results["seed003_table5_2"])
    papers_tests.TestSeed003Table53().test_claims(results["seed003_table5_3"])
    papers_tests.TestSeed003Table55().test_claims(results["seed003_table5_5"])
    papers_tests.TestSeed001().test_claims(results["seed001_continuum"])
    papers_tests.TestSeed000().test_claims(results["seed000_continuum"])
    document = lxml.html.parse(str(out / "report.html")).getroot()
    for name, result_set in results.items():
        claims, figures, _, _ = html_rows(document, name)
        assert claims == dict(zip(result_set.claims()["claim"], result_set.claims()["verdict"])), name
        comparison = result_set.comparison()
        for (case, signal), verdicts in figures.items():
            rows = comparison[(comparison["case"] == case) & (comparison["signal"] == signal)]
            expected = sorted(v if v in ("holds", "fails", "n/a") else "value" for v in rows["verdict"])
            assert verdicts == expected, (name, case, signal)


# -- what the page says about a figure ------------------------------------------------------------

def test_figure_rows_give_a_signal_unit_only_to_metrics_in_that_unit(short_run):
    _, out = short_run
    document = lxml.html.parse(str(out / "report.html")).getroot()
    rows = document.xpath('//table[@id="claims"]//tr[@data-kind="figure"]')
    texts = {}
    for row in rows:
        texts.setdefault(row.get("data-metric"), row.xpath('string(.//span[@class="t"])'))
    assert texts["overshoot_pct"].endswith("overshoot [%]")  # not "overshoot [%] [mm]"
    assert texts["rise_time_s"].endswith("rise time [s]")
    assert texts["max_abs_error"].endswith("max |e| [deg]")
    assert texts["steady_state_error"].endswith("steady-state error [mm]")


def test_identical_traces_say_so_in_the_legend():
    from cosim.analysis.metrics import TrackedSignal
    from cosim.presentation.figures import _same_as_earlier

    t = [0.0, 1.0, 2.0]
    one = [TrackedSignal("joint 1", "deg", numpy.array(t), numpy.array([0.0, 1.0, 0.5]), numpy.zeros(3))]
    other = [TrackedSignal("joint 1", "deg", numpy.array(t), numpy.array([0.0, 1.0, 0.4]), numpy.zeros(3))]
    same = [TrackedSignal("joint 1", "deg", numpy.array(t), numpy.array([0.0, 1.0, 0.5]), numpy.zeros(3))]
    labels = _same_as_earlier([("run1", one), ("run3", other), ("run5", same)], {})
    assert labels == {"run1": "run1", "run3": "run3", "run5": "run5 (the same traces as run1)"}


def test_the_inset_repeats_the_papers_levels_not_the_rise_time_marker(short_run):
    """The rise-time marker is a horizontal segment at 90 %, not a level: the inset must not
    draw it across (it did, and stretched the inset's scale down to 90 %)."""
    from cosim.presentation import figures

    _, out = short_run
    results = load_result(out / "seed001_continuum")
    for case in ("bsc_noise", "fbsc_noise"):  # a settled first-order step in the 0.05 s of the short run
        series = results[case].timeseries
        time = series.index.to_numpy()
        for i in range(1, 7):
            start, final = series[f"plant.q[{i}]"].iloc[0], series[f"ref.q_ref[{i}]"].iloc[-1]
            series[f"plant.q[{i}]"] = start + (final - start) * (1 - numpy.exp(-(time - time[0]) / 0.002))
    insets = []
    original = figures._zoom_on_the_final_value

    def keep(ax, lines):
        original(ax, lines)
        insets.extend(ax.child_axes)

    figures._zoom_on_the_final_value = keep
    try:
        assert figures.step_figure(results, ["bsc_noise", "fbsc_noise"], {}) is not None
    finally:
        figures._zoom_on_the_final_value = original
    assert len(insets) == 6  # one per coordinate
    for inset in insets:
        levels = sorted({round(float(line.get_ydata()[0]), 6) for line in inset.get_lines()
                         if line.get_linestyle() in ("--", ":")})
        assert levels == [101.6, 103.0]  # the paper's overshoots of FBSC (1.6 %) and BSC (3 %)
