"""plan.py's warm-up (:mod:`planner.app.warm`): kernels ready before the clock, said once."""

import pytest

from planner.app import warm

pytestmark = pytest.mark.slow


def test_a_cold_warm_up_says_so_once_and_leaves_its_marker(tmp_path, monkeypatch):
    done = tmp_path / "kernels.warm"
    monkeypatch.setattr(warm, "marker", lambda filter_name: done)
    said = []
    warm.prepare_kernels(said.append)  # the child loads (or compiles) the Monte Carlo kernel
    assert len(said) == 1 and said[0].startswith("compiling the ekf estimation kernels once")
    assert f"about {warm.estimate_s():.0f} s" in said[0]
    assert done.exists()
    warm.prepare_kernels(said.append)  # warm: nothing to say
    assert len(said) == 1


def test_the_marker_names_the_kernel_module_and_lives_in_the_cache(monkeypatch, tmp_path):
    from estimation import compiled

    monkeypatch.setenv("COOPNAV_CACHE_DIR", str(tmp_path))
    path = warm.marker()
    assert path.parent == tmp_path and path.name.startswith(compiled.kernels().__name__)


def test_each_filter_has_its_own_marker(monkeypatch, tmp_path):
    # a ukf scenario's first run compiles the ukf kernels, even after an ekf warm-up
    from estimation import compiled

    monkeypatch.setenv("COOPNAV_CACHE_DIR", str(tmp_path))
    ekf, ukf = warm.marker("ekf"), warm.marker("ukf")
    assert ekf != ukf and ukf.name.startswith(compiled.kernels("ukf").__name__)
