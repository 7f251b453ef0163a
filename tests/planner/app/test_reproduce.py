"""planner.app.reproduce (`coopnav reproduce`): thesis rows, their cases, the report, the CLI."""

import importlib
import math
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def rep():
    return importlib.import_module("planner.app.reproduce")


def _row(rep, key):
    return next(r for r in rep.THESIS_ROWS if r.key == key)


# --------------------------------------------------------------------------- rows and cases


def test_every_thesis_row_is_there_once(rep):
    rows = rep.THESIS_ROWS
    assert len({r.key for r in rows}) == len(rows)
    # Table 4.1 and Table 4.2 have 11 rows each; the straight and RRT rows are in both.
    assert sum("4.1" in r.tables for r in rows) == 11
    assert sum("4.2" in r.tables for r in rows) == 11
    pairs = {r.wavelengths for r in rows if r.transition == "Different"}
    assert pairs == {(615.38, 666.67), (1600.0, 1142.86), (800.0, 1142.86), (2000.0, 1600.0)}
    # in phase and out of phase at the first wavelength of each pair, as the thesis lists them
    for first in (615.38, 1600.0, 800.0, 2000.0):
        same = {r.transition for r in rows if r.wavelengths == (first, first)}
        assert same == {"In phase", "Out phase"}
    assert all(len(r.amplitudes) == 2 for r in rows if r.sinusoid)
    assert {r.planner for r in rows if r.tree} == {"rrt", "rrt-iterative", "rrt-cost"}
    assert _row(rep, "straight-heading").scenario == "thesis-heading"


def test_cases_run_each_sinusoid_twice_and_the_rest_once(rep):
    cases = rep.cases()
    twice = [r for r in rep.THESIS_ROWS if r.sinusoid or r.tree]
    assert len(cases) == 2 * len(twice) + (len(rep.THESIS_ROWS) - len(twice))
    assert len({c.key for c in cases}) == len(cases)
    for row in rep.THESIS_ROWS:
        variants = sorted(c.variant for c in cases if c.row is row)
        if row.sinusoid:
            assert variants == sorted([rep.DEADLINE, rep.THESIS_AMPLITUDES])
        elif row.tree:
            assert variants == sorted([rep.SEEDS, rep.THESIS_HORIZON])
        else:
            assert variants == [rep.AS_IS]


def test_case_scenario_sets_the_wavelengths_and_only_the_thesis_variant_its_amplitudes(rep):
    row = _row(rep, "diff-1600-1143")
    solved = rep.case_scenario(rep.Case(row, rep.DEADLINE))
    given = rep.case_scenario(rep.Case(row, rep.THESIS_AMPLITUDES))
    assert solved.planners == {"sine-diff": {"wavelengths": [1600.0, 1142.86]}}
    assert given.planners == {
        "sine-diff": {"wavelengths": [1600.0, 1142.86], "amplitudes": [112.0, 79.6]}
    }
    assert rep.case_scenario(rep.Case(_row(rep, "straight"), rep.AS_IS)).planners == {}
    # the sampling rows also fly with the thesis's arrival (§4.8: about 170 s) as the horizon
    rrt = _row(rep, "rrt")
    assert rep.case_scenario(rep.Case(rrt, rep.SEEDS)).horizon == 140.0
    assert rep.case_scenario(rep.Case(rrt, rep.THESIS_HORIZON)).horizon == rrt.arrival == 170.0


def test_thesis_rms_and_verdict_in_standard_errors(rep):
    row = _row(rep, "diff-615-667")
    assert row.thesis_rms == pytest.approx(math.sqrt(2.974**2 + 4.86))
    # SE of the difference: √(var / runs + 4.86 / 1000)
    se = math.sqrt(5.0 / 1000 + 4.86 / 1000)
    assert rep.verdict(row, 2.974 + 1.5 * se, 5.0, 1000) == "agrees within 2 SE (+1.5 SE)"
    assert rep.verdict(row, 2.974 * 2, 5.0, 1000) == f"+100% ({2.974 / se:+.1f} SE)"
    # 5% off but 3 SE away: significant, though within the 10% tolerance
    assert rep.verdict(row, 2.974 * 1.05, 0.1, 1000).startswith("close: +5% (")
    # the same 10% difference agrees at 10 runs, where the SE is large
    assert rep.agrees(rep.verdict(row, 2.974 * 1.1, 5.0, 10))
    assert not rep.agrees(rep.verdict(row, 2.974 * 1.1, 5.0, 1000))


def test_median_seed_and_the_spread(rep):
    per = [{"evaluated": True, "solved": True, "mean": m} for m in (3.0, 1.0, 2.0)]
    per.insert(1, {"evaluated": False, "solved": False})
    assert rep.median_seed(per) == 3  # the seed whose mean is 2.0
    assert rep.median_seed([{"evaluated": False, "solved": False}]) is None


# --------------------------------------------------------------------------- measuring


def test_a_family_case_measures_the_split_and_its_amplitudes(rep):
    row = _row(rep, "diff-615-667")
    record, errors = rep.run_case(rep.Case(row, rep.THESIS_AMPLITUDES), 5, 1, 1.0, None)
    m = record["measured"]
    assert m["evaluated"] and m["solved"]
    assert m["amplitudes"] == [40.6, 44.65]  # flown as the thesis lists them
    assert m["late_s"] == 0.0 and max(m["arrival_time_s"]) < 140.0
    assert errors.shape == (5, 2)
    # RMS² = common² + relative²/4, exactly, for a pair
    common, relative = m["common_rmse"][0], m["relative_rmse"][0]
    assert m["rms"] ** 2 == pytest.approx(common**2 + relative**2 / 4, rel=1e-9)
    assert not rep.agrees(record["verdict"]) and "common-mode limit" in record["explanation"]


def test_a_family_that_breaks_the_scenario_is_evaluated_and_labelled(rep):
    # 2000 m out of phase with the solved 145 m amplitudes: the vehicles pass 10 m
    # apart, below min_separation; the family refuses it, the reproduction evaluates it.
    row = _row(rep, "outphase-2000")
    record, _ = rep.run_case(rep.Case(row, rep.DEADLINE), 5, 1, 1.0, None)
    m = record["measured"]
    assert m["evaluated"] and not m["solved"]
    assert any("min_separation" in v for v in m["violations"])
    assert "not a valid plan in our scenario, evaluated anyway" in record["explanation"]
    assert "(invalid plan†)" in rep._measured_cell(record)


def test_a_late_family_is_evaluated_and_says_by_how_much(rep, monkeypatch):
    late = rep.ThesisRow(
        "late", ("4.1",), "Sinusoidal", "In phase", 15.0, 100.0, "sine-inphase",
        wavelengths=(2000.0, 2000.0), amplitudes=(200.0, 200.0),
    )  # fmt: skip
    record, _ = rep.run_case(rep.Case(late, rep.THESIS_AMPLITUDES), 5, 1, 1.0, None)
    m = record["measured"]
    assert m["evaluated"] and not m["solved"] and m["late_s"] > 1.0
    assert m["late_s"] == pytest.approx(max(m["arrival_time_s"]) - 140.0)
    assert "deadline missed, evaluated anyway" in record["explanation"]
    assert f"(late {m['late_s']:.1f} s)" in rep._measured_cell(record)


def test_the_report_lists_every_thesis_row_beside_ours(rep):
    family_cases = [c for c in rep.cases() if not c.row.tree]
    tree = [c for c in rep.cases() if c.row.planner == "rrt"]  # first plan: quick
    assert len(tree) == 2
    records, errors = rep.run_all(family_cases + tree, 5, 1, 5.0, None)
    text = rep.report_markdown(records, [], {"out": "o", "runs": 5, "seeds": 1,
                                             "time_limit": 5.0}, 1.5)  # fmt: skip
    assert "**2 s**" in text
    for table in ("4.1", "4.2"):
        body = text.split(f"## Table {table}\n\n", 1)[1].split("\n\n", 1)[0]
        lines = body.splitlines()[2:]
        rows = [r for r in rep.THESIS_ROWS if table in r.tables and not r.tree]
        assert len(lines) == len(rows) == 8
        assert all(line.count("|") == 8 for line in lines)  # seven columns
        for row, line in zip(rows, lines, strict=True):
            assert f"| {row.mean:g} ± {row.var:g} |" in line
            assert line.startswith(f"| {row.motion} | {row.transition}")
            if row.sinusoid:  # both variants measured, beside the thesis's amplitudes
                assert re.search(
                    r"\| \d+\.\d\d ± \d+\.\d[^|]* \| \d+\.\d\d ± \d+\.\d[^|]* \|", line
                )
                assert " / ".join(f"{a:g}" for a in row.amplitudes) in line
    sampling = text.split("## The sampling planners\n\n", 1)[1].split("\n\n", 1)[0]
    assert "`rrt`: " in sampling and len(sampling.splitlines()) == 3  # measured: rrt only
    # the common-mode argument once, the rows refer to it
    assert text.count("no inter-vehicle measurement sees") == 1
    assert "below the common-mode limit (above)" in text
    # one evidence line per case, each with its common-mode split
    evidence = text.split("## Evidence per case", 1)[1].split("## Disagreements", 1)[0]
    assert all(f"| {r['key']} |" in evidence for r in records)
    assert all(line.count("|") <= 9 for line in evidence.splitlines() if line.startswith("|"))


# --------------------------------------------------------------------------- command line


def test_main_writes_the_report_and_figures(rep, tmp_path, monkeypatch, capsys):
    rows = (_row(rep, "straight"), _row(rep, "diff-615-667"))
    monkeypatch.setattr(rep, "THESIS_ROWS", rows)
    out = tmp_path / "out"
    assert rep.main(["--out", str(out), "--runs", "5", "--quiet"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert {"report.md", "reproduction.json", "boxplot_types.png", "boxplot_rows.png"} <= set(names)
    for kind in ("paths", "paths_xt", "errors", "final_error_hist"):
        assert f"fig_straight_{kind}.png" in names
        assert f"fig_diff-615-667-thesisA_{kind}.png" in names
    report = (out / "report.md").read_text()
    for name in names:  # every figure embedded, not listed by name
        if name.endswith(".png"):
            assert f"]({name})" in report, name
    seconds = re.search(r"\*\*(\d+) s\*\* \(", report)
    assert seconds is not None
    printed = capsys.readouterr().out
    assert f"in {seconds.group(1)} s" in printed
    # a second reproduction into the same --out replaces the set (before: report.md
    # was refused as a file plan.py does not write)
    assert rep.main(["--out", str(out), "--runs", "5", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == names


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--runs", "1"], r"--runs: expected an integer in \[2, "),
        (["--runs", "abc"], r"argument --runs: expected a positive integer, got 'abc'"),
        (["--seeds", "0"], r"argument --seeds: expected a positive integer, got '0'"),
        (["--time-limit", "-1"], r"argument --time-limit: expected a positive finite number"),
        ([], None),  # --out missing
    ],
)
def test_bad_arguments_are_one_line_exit_2_nothing_written(rep, tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    full = argv if message is None else ["--out", str(out), *argv]
    try:
        code = rep.main(full)
    except SystemExit as exc:  # argparse's errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert re.search(message or r"the following arguments are required: --out", err)
    assert list(tmp_path.iterdir()) == []
