"""The pipeline's shares (:mod:`planner.pipeline`); its behaviour is tested with the refiner."""

from planner import pipeline


def test_the_searches_leave_the_refiner_its_share():
    # the pass starts' searches end by PASS_SHARE, the planner's search takes SEARCH_SHARE
    # (more only for a first plan, never into the refiner's MIN_REFINE_SHARE)
    assert pipeline.PASS_SHARE + pipeline.SEARCH_SHARE + pipeline.MIN_REFINE_SHARE <= 1


def test_no_search_once_the_starts_took_its_time():
    # the starts ran past the cap (a late first plan may take the search up to it, never
    # into the refiner's share): the planner is not called at all
    import time

    from planner import registry
    from planner.problem.scenario import load_scenario

    sc = load_scenario("thesis")
    t0 = time.perf_counter() - 2.0  # the call began 2 s ago; the cap was 1 s after it
    r = pipeline._search(registry.entry("rrt-cost"), sc, 1, 0.5, 1.0, t0, lambda f, m: None)
    assert not r.solved and r.trajectory is None and "no search" in r.info["reason"]


def test_a_pair_in_open_space_takes_no_per_vehicle_search(monkeypatch):
    import time

    from planner import load_scenario
    from planner.refine import RefineParams

    asked = {}

    def fake_pass_plans(scenario, count, deadline, **kw):
        asked[scenario.name] = kw["vehicle_rounds"]
        return [], []

    monkeypatch.setattr(pipeline, "pass_plans", fake_pass_plans)
    for name in (
        "thesis",
        "examples/scenarios/team_beacon.toml",
        "examples/scenarios/obstacles.toml",
    ):
        sc = load_scenario(name)
        pipeline._extra_starts("rrt-cost", sc, 1, 10.0, time.perf_counter() + 1.0, RefineParams())
    rounds = pipeline.VEHICLE_ROUNDS
    assert asked == {"thesis": 0, "team-beacon": rounds, "obstacles": rounds}
