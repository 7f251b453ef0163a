"""Issue 21 items 5, 6, 7, 12, 13 and 16 (the reader): absurd values are one line, before any work.

Each test failed on the code before: σv = 1e150 and initial_cov = 1e308 raised
LinAlgError after planning; edge_time = 1e308 raised OverflowError in the tree;
deep nesting raised RecursionError from tomllib; σω = 1e150, a heading variance
of 1e6 rad² and initial_cov = 1e150 printed absurd tables with exit 0; a beacon's
sigma_range = 1e-160 passed the reader (its square is subnormal); 275 beacons ran
for minutes.
"""

import math

import pytest

from estimation import workload
from planner.app.cli import main
from planner.problem.scenario import ScenarioError, load_scenario, noise_limits

V6 = "initial_cov = [{}, {}, {}, 1.0, 1.0, 0.01]\n"
#: The most beacons two vehicles may hear over the thesis's 1400 steps: one range
#: row between them, one row a beacon and a vehicle.
FIT = max(
    b
    for b in range(500)
    if workload.run_operations(6, 1 + 2 * b, 1400) <= workload.MAX_RUN_OPERATIONS
)


def run(tmp_path, text, planner="counted"):
    sc = tmp_path / "s.toml"
    sc.write_text(text)
    out = tmp_path / "o"
    code = main(["--scenario", str(sc), "--planner", planner, "--runs", "2", "--out", str(out),
                 "--no-plots", "--quiet"])  # fmt: skip
    return code, out, sc


def beacons(count, sigma=3.0):
    return "".join(
        f"[[beacons]]\nposition = [{(k % 25) * 160.0}, {-900 + (k // 25) * 200.0}]\n"
        f"max_range = 1e9\nsigma_range = {sigma}\n"
        for k in range(count)
    )


@pytest.mark.parametrize(
    ("text", "key", "says"),
    [
        ("[noise]\nsigma_speed = 1e150\n", "noise.sigma_speed", "expected at most 1471"),
        ("[noise]\nsigma_turn_rate = 1e150\n", "noise.sigma_turn_rate", "within π rad"),
        ("[noise]\nsigma_turn_rate = 0.85\n", "noise.sigma_turn_rate", "expected at most 0.8396"),
        ("[noise]\nsigma_bearing = 4.0\n", "noise.sigma_bearing", "expected at most 3.142"),
        ("[noise]\nsigma_range = 1e6\n", "noise.sigma_range", "workspace diagonal 5504 m"),
        (V6.format(1e308, 1.0, 0.01), r"initial_cov[0]", "a position variance within"),
        (V6.format(1e150, 1e150, 0.01), r"initial_cov[0]", "expected at most 3.029e+07"),
        (V6.format(1.0, 1.0, 1e6), r"initial_cov[2]", "a heading variance within π² rad²"),
        (V6.format(1.0, 1.0, 9.9), r"initial_cov[2]", "expected at most 9.87"),
        (beacons(1, 1e-160), "beacons[0].sigma_range", "square is a normal float64"),
        ("[noise]\nsigma_range = 1e-160\n", "noise.sigma_range", "square is a normal float64"),
        (beacons(1, 1e7), "beacons[0].sigma_range", "workspace diagonal 5504 m"),
        (
            "[planners.rrt-cost]\nedge_time = 1e308\n",
            "planners.rrt-cost.edge_time",
            "expected a duration in (0, horizon = 140] s",
        ),
        ("[planners.rrt]\nto_go_step = 1e308\n", "planners.rrt.to_go_step", "horizon = 140"),
        (beacons(275), "beacons", f"at most {FIT} beacons fit this team and horizon"),
    ],  # fmt: skip
)
def test_an_absurd_value_is_one_line_naming_the_key_before_any_work(
    tmp_path, capsys, counted, text, key, says
):
    code, out, sc = run(tmp_path, text)
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith(f"error: {sc}: {key}: ") and says in err, err
    assert not counted and not out.exists()


def test_every_sigma_has_the_same_floor(tmp_path):
    # One rule: a beacon's sigma and the noise sigmas are refused at the same value.
    for value, ok in ((1.5e-154, True), (1.4e-154, False)):
        for text in (f"[noise]\nsigma_range = {value}\n", beacons(1, value),
                     f"[noise]\nsigma_speed = {value}\n"):  # fmt: skip
            sc = tmp_path / "s.toml"
            sc.write_text(text)
            if ok:
                load_scenario(sc)
            else:
                with pytest.raises(ScenarioError, match="square is a normal float64"):
                    load_scenario(sc)


def test_the_limits_follow_the_horizon_and_the_workspace():
    sc = load_scenario("thesis")
    limits = {key: limit for key, _, limit, _ in noise_limits(sc)}
    span = math.hypot(5000.0, 2300.0)
    root = math.sqrt(0.1 * 140.0)
    assert limits["noise.sigma_turn_rate"] == pytest.approx(math.pi / root)
    assert limits["noise.sigma_speed"] == pytest.approx(span / root)
    assert limits["noise.sigma_bearing"] == math.pi and limits["noise.sigma_range"] == span
    # the thesis's own values are far inside them
    assert all(value < limit / 100 for _, value, limit, _ in noise_limits(sc))


def test_deeply_nested_toml_is_invalid_toml(tmp_path, capsys, counted):
    code, out, sc = run(tmp_path, "a = " + "[" * 50_000 + "]" * 50_000 + "\n")
    assert code == 2 and not counted and not out.exists()
    assert capsys.readouterr().err == f"error: {sc}: invalid TOML: values nested too deeply\n"


def test_the_beacons_that_fit_are_accepted(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(beacons(FIT))
    assert len(load_scenario(sc).beacons) == FIT
    sc.write_text(beacons(FIT + 1))
    with pytest.raises(ScenarioError, match=f"at most {FIT} beacons fit"):
        load_scenario(sc)
