"""Test configuration: derandomized hypothesis, OMPL seeded once, the kernel warmed once.

OMPL's global generator can be seeded only before any OMPL object draws from it,
so it is seeded here, at import, before any test runs: the OMPL planners in the
tests then draw a fixed stream for a given selection of tests instead of a
fresh one each session, and an iteration cap that solves once solves every time.

The numba kernels compile (or load from their on-disk cache) in the session
fixture, before any test starts its clock, so no time-limited test pays for it.
The Monte Carlo kernel has one specialisation, so nothing later compiles again
(``tests/test_montecarlo.py::test_kernel_compiles_once`` pins that).  A run of
many tests, the slow ones among them (:data:`SUITE`: the whole suite), first
compiles every filter's kernels with ``coopnav warm``'s
:func:`planner.app.warm.compile_kernels`, one process per core: with an empty
cache that is most of the suite's time, and the tests would otherwise compile
them one after another in this process.
"""

import pytest
from hypothesis import settings
from ompl import util as ou

from estimation import montecarlo

settings.register_profile("coopnav", derandomize=True, deadline=None)
settings.load_profile("coopnav")
ou.RNG.setSeed(20261212)


#: Selected tests (slow ones among them) from which a run compiles every filter's kernels first.
SUITE = 300


@pytest.fixture(scope="session", autouse=True)
def _warm_kernels(request) -> None:
    items = request.session.items
    if len(items) >= SUITE and any(item.get_closest_marker("slow") for item in items):
        from estimation import filters
        from planner.app import warm

        say = None
        reporter = request.config.pluginmanager.getplugin("terminalreporter")
        capture = request.config.pluginmanager.getplugin("capturemanager")
        if reporter is not None and capture is not None:

            def say(line: str) -> None:
                with capture.global_and_fixture_disabled():
                    reporter.write_line(f"coopnav warm: {line}")

        try:
            warm.compile_kernels(filters.filter_names(), say=say)
        except RuntimeError as exc:  # the tests that use that kernel compile it and fail there
            if say is not None:
                say(str(exc))
    montecarlo.warm_up()


@pytest.fixture(scope="session")
def load_example():
    """``load_example("sweep")``: the script ``examples/sweep.py`` imported as a module."""
    import importlib.util
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, root / "examples" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses resolve annotations through it
        spec.loader.exec_module(module)
        return module

    return load
