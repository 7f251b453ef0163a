"""The pipeline's shares (:mod:`planner.pipeline`); its behaviour is tested with the refiner."""

from planner import pipeline


def test_the_searches_leave_the_refiner_its_share():
    # the pass starts' searches end by PASS_SHARE, the planner's search takes SEARCH_SHARE
    # (more only for a first plan, never into the refiner's MIN_REFINE_SHARE)
    assert pipeline.PASS_SHARE + pipeline.SEARCH_SHARE + pipeline.MIN_REFINE_SHARE <= 1
