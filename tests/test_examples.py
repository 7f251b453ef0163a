"""Every script in ``examples/`` imports, and its usage errors are one line and exit 2.

The scripts are not a package; each is loaded from its file as ``python
examples/NAME.py`` would run it (``examples/`` on ``sys.path``), without running
its ``main``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = sorted(p for p in EXAMPLES.glob("*.py"))


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(f"_example_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while it runs
    sys.path.insert(0, str(EXAMPLES))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(EXAMPLES))
    return module


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_example_imports_and_rejects_bad_usage_in_one_line(path, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", [str(path)])  # argparse's prog, as when run
    module = _load(path)
    if not hasattr(module, "main"):
        pytest.fail(f"{path.name} has no main(argv)")
    try:
        code = module.main(["--no-such-flag"])
    except SystemExit as done:  # argparse's exit
        code = done.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error:" in err[0], err  # or a required argument first


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--smoother-starts", "kalman"], "--smoother-starts: unknown start 'kalman'"),
        (["--thesis-plans", "zigzag"], "--thesis-plans: unknown plan 'zigzag'"),
        (["--thesis-runs", "1"], "--thesis-runs: expected 0 (skip) or at least 2"),
        (
            ["--sampled-smoother-runs", "51"],
            "--sampled-smoother-runs: expected 0 (skip) to --bound-samples (50), got 51",
        ),
        (
            ["--sampled-only", "--docs", "/no/such/filters.md"],
            "--sampled-only: /no/such/filters.md does not exist",
        ),
    ],
)
def test_filter_sweep_refuses_a_bad_option_in_one_line(argv, says, capsys, monkeypatch):
    path = EXAMPLES / "filter_sweep.py"
    monkeypatch.setattr(sys, "argv", [str(path)])
    assert _load(path).main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and says in err[0], err


def test_filter_sweep_s_sampled_truths_give_the_filter_the_nominal_start_and_odometry(
    monkeypatch,
):
    pytest.importorskip("gtsam")
    import numpy as np

    from estimation import smoother
    from estimation.bound import sample_truths

    path = EXAMPLES / "filter_sweep.py"
    monkeypatch.setattr(sys, "argv", [str(path)])
    sweep = _load(path)
    sc, traj, config = sweep._case(0.1)
    P0, mov = sc.initial_covariance(), traj.moving()
    truths = sample_truths(traj.states, traj.controls, P0, config, mov, 2,
                           np.random.default_rng(3))  # fmt: skip
    draws = sweep.truth_draws(traj, config, P0, truths, seed=3)
    steps = [int(mov[:, i].sum()) for i in range(2)]
    nominal = [
        smoother.motions(np.full(n, config.dt), traj.controls[mov[:, i], 2 * i : 2 * i + 2],
                         np.zeros((n, 2)), np.arange(n + 1))[0]
        for i, n in enumerate(steps)
    ]  # fmt: skip
    for r in range(2):
        assert not np.allclose(truths[0][r, 0], traj.states[0])  # the truth starts elsewhere
        problem, x0, _ = smoother.montecarlo_problem(truths[0][r], truths[1][r], mov, config,
                                                     draws[r], P0, 0)  # fmt: skip
        np.testing.assert_allclose(x0, traj.states[0], atol=1e-9)  # the nominal start
        for i in range(2):  # and the nominal controls as odometry
            np.testing.assert_allclose(problem.deltas[i], nominal[i], atol=1e-9)


def test_filter_sweep_sampled_only_rewrites_its_section_alone(tmp_path, capsys, monkeypatch):
    path = EXAMPLES / "filter_sweep.py"
    monkeypatch.setattr(sys, "argv", [str(path)])
    sweep = _load(path)
    head = sweep.SAMPLED_HEADING
    page = f"# Filters\n\nabove\n\n{head}\n\nold table\n\n## The smoother\n\nbelow\n"
    new = sweep.splice(page, f"\n\n{head}\n\nnew table\n")
    assert new == f"# Filters\n\nabove\n\n{head}\n\nnew table\n\n## The smoother\n\nbelow\n"
    assert sweep.splice(new, f"\n\n{head}\n\nold table\n") == page  # and back
    # a page without the section is refused before anything is measured
    docs = tmp_path / "filters.md"
    docs.write_text("# Filters\n\n## The smoother\n")
    assert sweep.main(["--sampled-only", "--docs", str(docs)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no section" in err[0] and "run the full sweep first" in err[0]
    assert docs.read_text() == "# Filters\n\n## The smoother\n"


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--reference", "x.json", "--reference-cost", "9.23"], "not allowed with argument"),
        (["--reference-cost", "0"], "--reference-cost"),
    ],
)
def test_convergence_refuses_two_references_or_a_bad_cost_in_one_line(
    argv, says, capsys, monkeypatch
):
    path = EXAMPLES / "convergence.py"
    monkeypatch.setattr(sys, "argv", [str(path)])
    try:
        code = _load(path).main(argv)
    except SystemExit as done:  # argparse's exit
        code = done.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error:" in err[0] and says in err[0], err


@pytest.mark.parametrize(
    ("argv", "page"), [([], "targets.md"), (["--seed-offset", "100"], "targets_heldout.md")]
)
def test_the_targets_held_out_run_writes_its_own_page(argv, page, monkeypatch):
    targets = _load(EXAMPLES / "targets.py")
    seen = {}
    monkeypatch.setattr(targets, "run", lambda args: seen.setdefault("args", args) and 0)
    targets.main(argv)
    assert seen["args"].results == Path("docs/results") / page


def test_cold_start_reads_the_compile_estimate_plan_py_prints():
    from planner.app import warm

    cold_start = _load(EXAMPLES / "cold_start.py")
    line = warm.compile_message("ekf")
    assert cold_start.estimate_of(f"noise\n{line}\nmore") == round(warm.estimate_s("ekf"))
    assert cold_start.estimate_of("planner rrt-cost+refine on thesis: planned in 4.9 s") is None


def test_cold_start_refuses_plan_py_out_after_the_separator(capsys):
    cold_start = _load(EXAMPLES / "cold_start.py")
    with pytest.raises(SystemExit) as done:
        cold_start.main(["--", "--out", "x"])
    assert done.value.code == 2
    assert capsys.readouterr().err.strip() == (
        "error: plan.py's --out is this script's own; pass --out before the --"
    )
