"""Issue 11 item 3 (D's part): inputs that gave a traceback with exit 1 now give one line, exit 2.

Before: a binary or Latin-1 scenario file raised UnicodeDecodeError; ``--seed
18446744073709551615`` with an OMPL planner overflowed ``ou.RNG.setSeed``.
Genuine bugs keep their traceback: only the known error classes become one line.
"""

import re

import pytest

from planner import ompl_baselines, registry
from planner.app.cli import main
from planner.registry import Entry


def run(tmp_path, *extra):
    out = tmp_path / "o"
    return main(["--runs", "2", "--out", str(out), "--no-plots", "--quiet", *extra]), out


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (bytes(range(256)) * 4, r"not a UTF-8 text file \(byte 0x80 at offset 128\)"),
        (
            'name = "caf\u00e9"\n'.encode("latin-1"),
            r"not a UTF-8 text file \(byte 0xe9 at offset 11\)",
        ),
    ],
    ids=["binary", "latin-1"],
)
def test_a_scenario_file_that_is_not_utf8_is_one_line(tmp_path, capsys, content, match):
    bad = tmp_path / "g.toml"
    bad.write_bytes(content)
    code, out = run(tmp_path, "--scenario", str(bad), "--planner", "straight")
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and not out.exists()
    assert err.startswith(f"error: {bad}: ") and re.search(match, err), err


def test_a_scenario_that_is_not_a_regular_file_is_one_line(tmp_path, capsys):
    code, out = run(tmp_path, "--scenario", "/dev/zero", "--planner", "straight")
    assert code == 2 and capsys.readouterr().err == "error: /dev/zero: not a regular file\n"


@pytest.mark.slow
def test_the_largest_seed_reaches_ompl(tmp_path, monkeypatch):
    # The first OMPL plan of a process seeds OMPL; pretend this is it (OMPL has drawn
    # already in the test session, so setSeed only warns and changes nothing).
    monkeypatch.setattr(ompl_baselines, "_SEEDED", [])
    code, out = run(tmp_path, "--planner", "ompl-rrt", "--seed", str(2**64 - 1))
    assert code == 0 and (out / "metrics.json").exists()


def test_ompl_seeds_are_seed_plus_one_and_wrap_at_64_bits():
    assert [ompl_baselines.ompl_seed(s) for s in (1, 41, 2**64 - 2)] == [2, 42, 2**64 - 1]
    assert ompl_baselines.ompl_seed(2**64 - 1) == 1
    assert 1 <= ompl_baselines.ompl_seed(10**30) <= 2**64 - 1


def test_a_seed_above_64_bits_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        run(tmp_path, "--planner", "straight", "--seed", str(2**64))
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.strip().endswith(
        f"--seed: expected an integer in [1, 2**64 - 1], got '{2**64}'"
    )


def test_a_genuine_bug_keeps_its_traceback(tmp_path, monkeypatch):
    # Decision: no catch-all in cli.main; only the known error classes become one line.
    def buggy(scenario, **kw):
        raise ZeroDivisionError("a bug")

    monkeypatch.setitem(registry._REGISTRY, "buggy", Entry("buggy", "test double", buggy))
    with pytest.raises(ZeroDivisionError, match="a bug"):
        run(tmp_path, "--planner", "buggy")
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # --out untouched, lock released
