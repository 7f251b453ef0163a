"""The planners' costs: one protocol, a registry by name, and references for each cost."""

import dataclasses
from dataclasses import dataclass, fields

import numpy as np
import pytest

from estimation import montecarlo
from estimation.layout import position_var
from estimation.observability import observability_gramian
from planner.costs import CostSpec, base, cost_names, make_cost, register_cost
from planner.costs.base import Candidates, team_rmse
from planner.costs.chord import chord_states
from planner.costs.gramian import GramianCost, GramianParams
from planner.costs.rollout import RolloutCost, RolloutParams
from planner.costs.sampled import SampledCost, SampledParams
from planner.evaluation.metrics import predicted_final_rmse
from planner.families import make_family
from planner.problem.filtering import filter_config
from planner.problem.params import read_params
from planner.problem.scenario import load_scenario
from planner.problem.tables import ScenarioError, Table
from planner.problem.trajectory import Trajectory
from planner.tree.params import CostRRTParams, TreeParams

TEAM = "examples/scenarios/team_beacon.toml"

SC = load_scenario("thesis")


def _path(rng, n, start):
    """A smooth path of ``n`` steps at about 3 m a step from ``start``."""
    heading = np.cumsum(rng.uniform(-0.01, 0.01, n))
    d = 3.0 * np.column_stack([np.cos(heading), np.sin(heading)])
    return np.vstack([start, start + np.cumsum(d, axis=0)])


# ---------------------------------------------------------------- the registry


def test_the_three_costs_are_registered_and_are_the_cost_mode_choices():
    assert set(cost_names()) == {"rollout", "sampled", "gramian"}
    choices = {f.name: f.metadata.get("choices") for f in fields(TreeParams)}["cost_mode"]
    assert tuple(choices()) == cost_names()
    for name in cost_names():
        cost = make_cost(name, SC, TreeParams(cost_mode=name).cost_spec().params)
        assert cost.name == name
        assert make_cost(name, SC).params() == cost.params()  # defaults either way
    assert isinstance(make_cost("sampled", SC, {"sample_runs": 7}), SampledCost)
    assert (
        make_cost(
            "sampled", SC, TreeParams(sample_runs=7, cost_mode="sampled").cost_spec().params
        ).sample_runs
        == 7
    )
    measure = make_cost("gramian", SC, {"measure": "inv_cond"}).gramian_measure
    assert measure == "inv_cond"


def test_unknown_or_twice_registered_costs_are_refused():
    with pytest.raises(ValueError, match=r"expected cost mode in \(.*'rollout'.*\), got 'bogus'"):
        make_cost("bogus", SC)
    with pytest.raises(ValueError, match="cost 'rollout' registered twice"):
        register_cost("rollout")(RolloutCost)


def test_a_new_cost_is_one_registered_class(monkeypatch):
    monkeypatch.setattr(base, "_COSTS", dict(base._COSTS))

    @register_cost("slowest")
    @dataclass(frozen=True, eq=False)
    class Slowest(RolloutCost):
        """Toy cost: prefers the candidate that has flown the fewest steps."""

        def candidate_scores(self, candidates, rng=None):
            return -candidates.steps.astype(float)

    cost = make_cost("slowest", SC)
    assert isinstance(cost, Slowest) and cost.name == "slowest"
    assert "slowest" in cost_names()


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (RolloutCost, {"to_go_step": 0.05}, r"expected to_go_step ≥ dt, got 0\.05"),
        (SampledCost, {"sample_runs": 1}, r"expected sample_runs ≥ 2, got 1"),
        (GramianCost, {"gramian_measure": "max_eig"}, r"expected gramian_measure in"),
        (RolloutCost, {"reduce": "median"}, r"expected cost_reduce in \('mean', 'max'\)"),
        (SampledCost, {"reduce": "sum"}, r"expected cost_reduce in \('mean', 'max'\)"),
    ],
)
def test_bad_cost_parameters_are_refused(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(SC, **kwargs)


# ---------------------------------------------------------------- references


def test_chord_states_are_the_trajectorys_states_and_controls():
    rng = np.random.default_rng(3)
    a = _path(rng, 60, np.array([0.0, 0.0]))
    b = _path(rng, 45, np.array([0.0, 300.0]))  # arrives first, then holds
    traj = Trajectory.from_positions(SC.dt, (a, b))
    positions = np.stack([a, np.vstack([b, np.repeat(b[-1:], 15, axis=0)])], axis=1)
    moving = np.ones((60, 2), dtype=bool)
    moving[45:, 1] = False
    states, controls = chord_states(positions, moving, SC.dt)
    np.testing.assert_allclose(states, traj.states, atol=1e-9)
    np.testing.assert_allclose(controls, traj.controls, atol=1e-9)
    # batched over candidates: the same for each
    batched, _ = chord_states(np.stack([positions] * 3), np.stack([moving] * 3), SC.dt)
    np.testing.assert_array_equal(batched, np.stack([states] * 3))


def _candidates(positions, moving, cost, arrived):
    """Candidates ending at the last sample, from the origin's zero covariance."""
    c = len(positions)
    P0 = np.zeros((c, 6, 6))
    hist = cost.edge_rollout(P0, positions, moving)
    var = position_var(hist[:, -1])
    return Candidates(
        positions=positions,
        moving=moving,
        steps=np.full(c, positions.shape[1] - 1),
        cov=hist[:, -1],
        arrived=arrived,
        arrival_var=np.where(arrived, var, np.nan),
        arrival_local=np.where(arrived, positions.shape[1] - 1, -1),
        parent_cov=P0,
        parent_arrived=np.zeros_like(arrived),
        cost_state=None,
    )


def test_an_arrived_candidates_rollout_score_is_its_predicted_final_rmse():
    rng = np.random.default_rng(4)
    positions = np.stack(
        [np.stack([_path(rng, 30, [0.0, 0.0]), _path(rng, 30, [0.0, 300.0])], 1) for _ in range(4)]
    )
    moving = np.ones((4, 30, 2), dtype=bool)
    cost = RolloutCost(SC)
    done = _candidates(positions, moving, cost, np.ones((4, 2), dtype=bool))
    np.testing.assert_array_equal(cost.candidate_scores(done), team_rmse(done.arrival_var))
    # not arrived: the straight-line continuation adds drift
    open_ = _candidates(positions, moving, cost, np.zeros((4, 2), dtype=bool))
    assert np.all(cost.candidate_scores(open_) > team_rmse(position_var(open_.cov)))


def test_with_goals_aims_the_continuation():
    goals = np.array([[2000.0, 500.0], [2000.0, 800.0]])
    cost = RolloutCost(SC).with_goals(goals, 10.0)
    start = np.array([[[0.0, 0.0], [0.0, 300.0]]])
    path, moving, k = cost.straight_on(start, np.zeros((1, 2), dtype=bool))
    end = path[0, k[0], [0, 1]]
    np.testing.assert_allclose(np.linalg.norm(end - goals, axis=-1), 10.0, atol=1e-9)
    assert RolloutCost(SC).tolerance == SC.goal_tolerance


def test_the_gramian_cost_accumulates_the_observability_gramian_of_the_samples():
    rng = np.random.default_rng(5)
    positions = np.stack([_path(rng, 40, [0.0, 0.0]), _path(rng, 40, [0.0, 300.0])], 1)[None]
    cost = GramianCost(SC)
    root = cost.root_state(positions[0, 0])
    W = cost.edge_state(root[None], positions, np.array([25]))
    X = np.zeros((26, 6))
    X[:, [0, 1]] = positions[0, :26, 0]
    X[:, [3, 4]] = positions[0, :26, 1]
    R = filter_config(SC).meas_cov
    np.testing.assert_allclose(W[0], SC.dt * observability_gramian(X, "range", meas_cov=R))


def test_the_sampled_cost_takes_a_singular_initial_covariance_and_equals_the_simulation():
    rng = np.random.default_rng(6)
    positions = np.stack([_path(rng, 20, [0.0, 0.0]), _path(rng, 20, [0.0, 300.0])], 1)[None]
    moving = np.ones((1, 20, 2), dtype=bool)
    u = np.array([1.0, 0.5, 0.0, 1.0, 0.5, 0.0])
    P0 = 4.0 * np.outer(u, u)[None]  # rank 1: the vehicles' errors fully correlated
    at = np.array([[20, 20]])
    cost = SampledCost(SC, sample_runs=50)
    got = cost.sampled_var(P0, positions, moving, at, np.random.default_rng(7))
    config = filter_config(SC)
    states, controls = chord_states(positions[0], moving[0], SC.dt)
    draws = montecarlo.draw_noise(np.random.default_rng(7), 50, 20, config.measurement_dim)
    res = montecarlo.simulate(states, controls, moving[0], (20, 20), config, draws, P0[0])
    np.testing.assert_array_equal(got[0], res.sq_error[:, 20, [0, 1]].mean(axis=0))
    assert np.all(np.isfinite(got)) and np.all(got > 0)


def test_the_sampled_cost_is_prepared_before_the_planning_clock(monkeypatch):
    # Before: the numba kernel compiled inside the first search (33 s on a fresh
    # install, charged to --time-limit).  Now prepare() runs before the clock.
    from planner import registry
    from planner.costs.sampled import SampledCost
    from planner.tree import base

    calls = []
    monkeypatch.setattr(
        SampledCost, "prepare", staticmethod(lambda name: calls.append(("prepare", name)))
    )
    real = base.time.perf_counter
    monkeypatch.setattr(base.time, "perf_counter", lambda: calls.append("clock") or real())
    sc = dataclasses.replace(
        SC, planners={"rrt-cost": {"cost_mode": "sampled", "max_iterations": 1}}
    )
    registry.get("rrt-cost")(sc, seed=1, time_limit=30.0)
    assert calls[:2] == [("prepare", "ekf"), "clock"]  # the scenario's filter, before the clock
    calls.clear()
    registry.get("rrt-cost")(dataclasses.replace(SC, planners={}), seed=1, time_limit=0.2)
    assert not [c for c in calls if c != "clock"]  # the rollout cost needs no more preparation


def test_a_tree_planner_made_for_a_library_solve_prepares_its_filters_kernels(monkeypatch):
    # README's library example: make_planner, then setup.solve(30.0).  On a fresh
    # install the rollout kernel compiled inside that solve (minutes: no plan in
    # 30 s); the planner now prepares the scenario's filter's kernels when made.
    import planner

    calls = []
    monkeypatch.setattr(base, "prepare_cost", lambda name, f: calls.append((name, f)))
    sc = dataclasses.replace(SC, filter_kind="ukf")
    problem = planner.make_problem(sc, seed=1)
    try:
        planner.make_planner("rrt-cost", problem, seed=1, max_iterations=1)
    finally:
        problem.release()
    assert calls == [("rollout", "ukf")]


# ---------------------------------------------------------------- the cost table


def _read(table):
    return read_params(CostRRTParams, Table(table, "run.toml", "planners.rrt-cost"))


def test_the_cost_table_chooses_the_cost_and_its_own_parameters():
    nested = _read({"cost": {"mode": "gramian", "measure": "inv_cond", "to_go_step": 4.0}})
    flat = _read({"cost_mode": "gramian", "gramian_measure": "inv_cond", "to_go_step": 4.0})
    assert (
        nested.cost_spec()
        == flat.cost_spec()
        == CostSpec("gramian", GramianParams(to_go_step=4.0, measure="inv_cond"))
    )
    assert (
        _read({}).cost_spec()
        == _read({"cost": {}}).cost_spec()
        == CostSpec("rollout", RolloutParams())
    )
    assert _read({"cost": {"mode": "sampled", "sample_runs": 5}}).cost_spec().params == (
        SampledParams(sample_runs=5)
    )
    cost = _read({"cost": {"mode": "sampled", "sample_runs": 5}}).cost_spec().build(SC)
    assert isinstance(cost, SampledCost) and cost.sample_runs == 5


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"cost": {"mode": "bogus"}},
         "run.toml: planners.rrt-cost.cost.mode: expected one of 'rollout', 'gramian', "
         "'sampled', got 'bogus'"),
        ({"cost": {"measure": "inv_cond"}},
         "run.toml: planners.rrt-cost.cost.measure: unknown key (allowed: reduce, to_go_step)"),
        ({"cost": {"mode": "sampled", "sample_runs": 1}},
         "run.toml: planners.rrt-cost.cost: expected sample_runs ≥ 2, got 1"),
        ({"cost": {"mode": "gramian", "measure": 3}},
         "run.toml: planners.rrt-cost.cost.measure: expected a string, got int 3"),
        ({"cost": 3}, "run.toml: planners.rrt-cost.cost: expected a table, got int"),
        ({"cost_mode": "sampled", "cost": {"mode": "sampled"}},
         "run.toml: planners.rrt-cost: the cost is set twice: by cost_mode and by the cost table"),
        ({"sample_runs": 7, "cost": {}},
         "run.toml: planners.rrt-cost: the cost is set twice: by sample_runs and by the cost "
         "table"),
    ],
)  # fmt: skip
def test_a_bad_cost_table_is_one_line_naming_the_key(table, message):
    with pytest.raises(ScenarioError) as err:
        _read(table)
    assert str(err.value) == message


@pytest.mark.parametrize("reduce", ["mean", "max"])
def test_the_rollout_cost_of_a_plan_is_the_numpy_rollouts_predicted_final_error(reduce):
    traj, _ = make_family("sine-diff", SC)
    want = team_rmse(np.square(predicted_final_rmse(traj, SC)), reduce)
    got = make_cost("rollout", SC, {"reduce": reduce}).evaluate(traj)
    assert got == pytest.approx(float(want), rel=1e-9, abs=0)
    # the sampled cost rates a whole plan as the rollout does: its runs only guide the search
    assert make_cost("sampled", SC, {"reduce": reduce}).evaluate(traj) == got
    with pytest.raises(ValueError, match=r"scenario's 3 vehicles, got 2"):
        make_cost("rollout", load_scenario(TEAM)).evaluate(traj)


def test_the_rollout_cost_plans_with_the_scenarios_filter():
    # With an uncertain initial heading the UKF's sigma points predict another covariance
    # than the EKF's linearisation; the InEKF linearised at the nominal states is the EKF
    # in other coordinates (A(x_{k+1})⁻¹ F A(x_k) = I along the model's own steps).
    sc = dataclasses.replace(SC, initial_cov=(1.0, 1.0, 0.01, 1.0, 1.0, 0.01))
    traj, _ = make_family("sine-diff", sc)
    cost = {
        name: make_cost("rollout", dataclasses.replace(sc, filter_kind=name)).evaluate(traj)
        for name in ("ekf", "ukf", "inekf", "inekf-iter")
    }
    assert cost["ukf"] != pytest.approx(cost["ekf"], rel=1e-5)  # 4e-4 apart at σθ0 = 0.1 rad
    assert cost["inekf"] == pytest.approx(cost["ekf"], rel=1e-6)
    # along nominal states the iterated InEKF iterates nothing: the InEKF's covariance
    assert cost["inekf-iter"] == pytest.approx(cost["inekf"], rel=1e-12)
