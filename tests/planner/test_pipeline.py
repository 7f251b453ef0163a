"""The pipeline's shares (:mod:`planner.pipeline`); its behaviour is tested with the refiner."""

import dataclasses

import pytest

from planner import pipeline
from planner.problem.scenario import load_scenario


@pytest.mark.parametrize("n, share", [(2, 0.2), (3, 0.3), (4, 0.4), (8, 0.5)])
def test_the_search_share_grows_with_the_team_up_to_its_cap(n, share):
    sc = load_scenario("examples/scenarios/team_chain.toml")  # four vehicles
    vehicles = (sc.vehicles * 2)[:n]
    team = dataclasses.replace(sc, vehicles=vehicles, links=())
    assert pipeline.search_share(team) == pytest.approx(share)
    assert pipeline.search_share(team) + pipeline.MIN_REFINE_SHARE <= 1
