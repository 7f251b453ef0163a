"""plan.py's warm-up (:mod:`planner.app.warm`): kernels ready before the clock, said once."""

import os
import time

import pytest

from planner.app import warm

pytestmark = pytest.mark.slow


def test_a_cold_warm_up_says_so_once_and_leaves_its_marker(tmp_path, monkeypatch):
    monkeypatch.setattr(warm, "marker", lambda filter_name, job: tmp_path / f"{job}.warm")
    said = []
    warm.prepare_kernels(said.append)  # the child loads (or compiles) the Monte Carlo kernel
    assert len(said) == 1 and said[0].startswith("compiling the ekf estimation kernels once")
    assert f"about {warm.estimate_s():.0f} s" in said[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["monte-carlo.warm", "rollouts.warm"]
    warm.prepare_kernels(said.append)  # warm: nothing to say
    assert len(said) == 1


def test_the_estimate_is_each_filters_own_and_adds_up_on_one_core(monkeypatch):
    from estimation import filters

    assert set(warm.COLD_COMPILE_S) == set(filters.filter_names())  # a built-in is measured
    monkeypatch.setattr(warm, "cores", lambda: 2)
    two = {name: warm.estimate_s(name) for name in warm.COLD_COMPILE_S}
    assert two["ekf"] == warm.PLAN_COMPILE_EKF_S  # the measured first run
    # side by side, the planning waits for the rollouts job only: the slower it is, the longer
    rollouts = {n: jobs["rollouts"] for n, jobs in warm.COLD_COMPILE_S.items()}
    assert sorted(two, key=two.get) == sorted(rollouts, key=rollouts.get)
    assert len(set(two.values())) > 1
    assert "the Monte Carlo kernel finishes while it plans" in warm.compile_message()
    plug_in = warm.estimate_s("a-plug-in")
    assert plug_in == max(two.values())  # a filter not measured: as the slowest one
    monkeypatch.setattr(warm, "cores", lambda: 1)
    for name in warm.COLD_COMPILE_S:  # on one core the jobs run in turn: longer
        assert warm.estimate_s(name) > two[name]
    assert "while it plans" not in warm.compile_message()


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


@pytest.fixture
def fake_jobs(monkeypatch, tmp_path):
    """Two cheap child jobs in place of the kernels: one that succeeds, one that fails."""
    jobs = {"ok": ("json", "dumps", "a json dump"), "bad": ("json", "loads", "a json load")}
    monkeypatch.setattr(warm, "JOBS", jobs)
    monkeypatch.setattr(warm, "marker", lambda f, job: tmp_path / f"{f}.{job}.warm")
    return tmp_path


def test_compile_kernels_runs_each_job_once_and_skips_the_warm_ones(fake_jobs):
    said = []
    seconds = warm.compile_kernels(["ekf", "ukf"], ("ok",), workers=2, say=said.append)
    assert sorted(seconds) == [("ekf", "ok"), ("ukf", "ok")]
    assert (fake_jobs / "ekf.ok.warm").exists() and (fake_jobs / "ukf.ok.warm").exists()
    assert len(said) == 2 and all(line.startswith(("[1/2] a json dump of", "[2/2] a json dump of"))
                                  for line in said)  # fmt: skip
    assert warm.compile_kernels(["ekf", "ukf"], ("ok",), say=said.append) == {}
    assert len(said) == 2


def test_a_failed_job_is_named_with_its_last_error_line_and_leaves_no_marker(fake_jobs):
    with pytest.raises(RuntimeError, match=r"a json load of ekf \(exit 1\): .*JSONDecodeError"):
        warm.compile_kernels(["ekf"], ("ok", "bad"), workers=1)
    assert (fake_jobs / "ekf.ok.warm").exists() and not (fake_jobs / "ekf.bad.warm").exists()


def test_an_unknown_job_or_filter_is_refused_before_any_work(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("COOPNAV_CACHE_DIR", str(tmp_path))
    with pytest.raises(ValueError, match="unknown kernel job 'nope'"):
        warm.compile_kernels(["ekf"], ("nope",))
    with pytest.raises(SystemExit) as exc:
        warm.main(["--filters", "nope"])
    assert exc.value.code == 2 and "invalid choice: 'nope'" in capsys.readouterr().err
    assert list(tmp_path.glob("*.warm")) == []


_FAKE_JOBS = """
import os, pathlib, time

LOADED = []


def fast(filter_name):
    LOADED.append(("rollouts", filter_name))


def slow(filter_name):
    here = pathlib.Path(__file__).parent
    (here / "slow.pid").write_text(str(os.getpid()))
    go = here / "go"
    t0 = time.monotonic()
    while not go.exists() and time.monotonic() - t0 < 120:  # a backstop, not a timing
        time.sleep(0.02)
    LOADED.append(("monte-carlo", filter_name))
"""


@pytest.fixture
def plan_jobs(monkeypatch, tmp_path):
    """plan.py's two jobs as a fake module: the rollouts at once, the Monte Carlo on a signal."""
    (tmp_path / "fake_plan_jobs.py").write_text(_FAKE_JOBS)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))  # the children import it too
    jobs = {"monte-carlo": ("fake_plan_jobs", "slow", "the slow job"),
            "rollouts": ("fake_plan_jobs", "fast", "the fast job")}  # fmt: skip
    monkeypatch.setattr(warm, "JOBS", jobs)
    monkeypatch.setattr(warm, "marker", lambda f, job: tmp_path / f"{f}.{job}.warm")
    import fake_plan_jobs

    fake_plan_jobs.LOADED.clear()
    return tmp_path, fake_plan_jobs


def test_plan_kernels_plans_once_the_rollouts_are_loaded_and_waits_for_the_monte_carlo(
    plan_jobs, monkeypatch
):
    tmp_path, fake = plan_jobs
    monkeypatch.setattr(warm, "cores", lambda: 2)
    said, preloaded = [], []
    with warm.plan_kernels(said.append, "ekf", lambda: preloaded.append(True)) as monte_carlo:
        # the planners' job is done and loaded here; the Monte Carlo one still compiles
        assert (tmp_path / "ekf.rollouts.warm").exists() and fake.LOADED == [("rollouts", "ekf")]
        assert not (tmp_path / "ekf.monte-carlo.warm").exists() and preloaded == [True]
        (tmp_path / "go").touch()
        monte_carlo()
        assert (tmp_path / "ekf.monte-carlo.warm").exists()
        assert fake.LOADED == [("rollouts", "ekf"), ("monte-carlo", "ekf")]
    assert said[0].startswith("compiling the ekf estimation kernels once")
    assert said[1:] == ["waiting for the Monte Carlo kernel to finish compiling"]
    with warm.plan_kernels(said.append, "ekf") as monte_carlo:  # warm: loads, says nothing
        monte_carlo()
    assert len(said) == 2 and len(fake.LOADED) == 4


def test_plan_kernels_on_one_core_compiles_both_before_the_plan(plan_jobs, monkeypatch):
    tmp_path, fake = plan_jobs
    monkeypatch.setattr(warm, "cores", lambda: 1)
    (tmp_path / "go").touch()
    with warm.plan_kernels(None, "ekf") as monte_carlo:
        assert (tmp_path / "ekf.monte-carlo.warm").exists()
        assert (tmp_path / "ekf.rollouts.warm").exists()
        monte_carlo()
    assert sorted(fake.LOADED) == [("monte-carlo", "ekf"), ("rollouts", "ekf")]


def test_leaving_plan_kernels_early_stops_the_compile(plan_jobs, monkeypatch):
    tmp_path, fake = plan_jobs
    monkeypatch.setattr(warm, "cores", lambda: 2)
    pid = tmp_path / "slow.pid"
    with pytest.raises(KeyboardInterrupt), warm.plan_kernels(None, "ekf"):
        for _ in range(6000):  # until the Monte Carlo child runs (a backstop of minutes)
            if pid.exists() and pid.read_text():
                break
            time.sleep(0.02)
        raise KeyboardInterrupt  # e.g. Ctrl-C while planning
    with pytest.raises(ProcessLookupError):  # killed and reaped
        os.kill(int(pid.read_text()), 0)
    assert not (tmp_path / "ekf.monte-carlo.warm").exists()
    assert fake.LOADED == [("rollouts", "ekf")]
