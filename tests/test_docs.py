"""The documentation: it builds strictly, stays inside the repository, and matches the code.

The site is built once (``mkdocs build --strict``: a broken link, a missing page or
anchor fails); the scenario page must list exactly the keys the scenario reader
accepts, recorded from the reader itself, and its example must be read as written.
"""

from __future__ import annotations

import dataclasses
import html
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest

from planner import registry
from planner.app import console, reference
from planner.problem.mapping import scenario_to_mapping
from planner.problem.scenario import scenario_from_dict
from planner.problem.tables import Table

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").rglob("*.md"))
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
SCHEME = re.compile(r"^[a-z][a-z0-9+.-]*:", re.IGNORECASE)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def _page(site: Path, name: str) -> str:
    return html.unescape((site / name / "index.html").read_text(encoding="utf-8"))


@pytest.mark.slow
def test_the_site_builds_strictly(site):
    assert (site / "index.html").exists() and (site / "scenario" / "index.html").exists()


# --------------------------------------------------------------------------- links


def _links(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"```.*?```", "", text, flags=re.S)  # code blocks hold no links
    found = [m.group(1) for m in LINK.finditer(text)]
    found += re.findall(r"""(?:href|src)=["']([^"']+)["']""", text)
    return found


@pytest.mark.parametrize("path", [ROOT / "README.md", *PAGES], ids=lambda p: p.name)
def test_every_link_stays_inside_the_repository(path):
    for target in _links(path):
        assert not SCHEME.match(target), f"{path.name}: {target} points outside the repository"
        file = target.split("#", 1)[0]
        if not file:  # an anchor on the same page (mkdocs checks those)
            continue
        resolved = (path.parent / file).resolve()
        assert resolved.is_relative_to(ROOT), f"{path.name}: {target} leaves the repository"
        assert resolved.exists(), f"{path.name}: {target} does not exist"


@pytest.mark.parametrize("path", [ROOT / "README.md", *PAGES], ids=lambda p: p.name)
def test_no_page_sends_readers_to_files_outside_a_clone(path):
    text = path.read_text(encoding="utf-8")
    assert "../shared" not in text and "DESIGN.md" not in text and "seed/thesis" not in text


# --------------------------------------------------------------------------- scenario keys


def _example() -> dict[str, Any]:
    text = (ROOT / "docs" / "scenario.md").read_text(encoding="utf-8")
    block = re.search(r"```toml\n(.*?)```", text, re.S)
    assert block, "docs/scenario.md has no TOML example"
    return tomllib.loads(block.group(1))


def _accepted_keys(monkeypatch, data: dict[str, Any]) -> set[str]:
    """The dotted keys the scenario reader allows while it reads ``data``."""
    seen: dict[str, set[str]] = {}
    original = Table.of.__func__

    def spy(cls, value, source, path, allowed):
        seen.setdefault(re.sub(r"\[\d+\]", "[]", path), set()).update(allowed)
        return original(cls, value, source, path, allowed)

    monkeypatch.setattr(Table, "of", classmethod(spy))
    scenario_from_dict(data, "example.toml")
    return {f"{p}.{k}" if p else k for p, keys in seen.items() for k in keys}


def test_the_scenario_page_lists_exactly_the_keys_the_reader_accepts(monkeypatch):
    # the example has every table, so every table's reader runs
    accepted = _accepted_keys(monkeypatch, _example())
    documented = {d.key for d in reference.SCENARIO_KEYS}

    def parent_of_documented(key: str) -> bool:
        return any(d.startswith((key + ".", key + "[]")) for d in documented)

    assert {k for k in accepted if k not in documented and not parent_of_documented(k)} == set()
    assert documented - accepted == set()


def test_every_scenario_and_planner_key_is_on_the_built_page(site):
    page = _page(site, "scenario")
    for doc in reference.SCENARIO_KEYS:
        assert f"<code>{doc.key}</code>" in page, doc.key
    for name in registry.names():
        entry = registry.entry(name)
        assert f"<code>[planners.{name}]</code>" in page, name
        for field in dataclasses.fields(entry.params) if entry.params else ():
            assert f"<code>{field.name}</code>" in page, (name, field.name)


def _flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            out |= _flatten(v, f"{prefix}.{k}" if prefix else k)
        return out
    if isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        out = {}
        for i, v in enumerate(value):
            out |= _flatten(v, f"{prefix}[{i}]")
        return out
    return {prefix: value}


def _numbers(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return [_numbers(v) for v in value]
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else value


def test_the_page_example_is_read_as_written():
    written = _example()
    # keys the thesis preset does not set, so that defaults cannot hide a misread
    assert {"initial_cov", "links", "beacons", "obstacles", "planners"} <= set(written)
    scenario = scenario_from_dict(written, "example.toml")
    registry.check_tables(scenario)
    read = _flatten(scenario_to_mapping(scenario))
    for key, value in _flatten(written).items():
        assert _numbers(read[key]) == _numbers(value), key


def test_the_reference_defaults_come_from_the_thesis_preset():
    table = reference.scenario_table()
    assert "| `horizon` | s | deadline by which every vehicle must arrive | `140` |" in table
    assert "| `noise.sigma_turn_rate` | rad/s | turn-rate odometry noise σω | `0.003` |" in table


def test_the_api_reference_renders_the_library_functions(site):
    page = _page(site, "api")
    for name in ("make_problem", "make_planner", "solution_trajectory", "predicted_final_error",
                 "evaluate"):  # fmt: skip
        assert f'id="planner.{name}"' in page, name
    assert 'id="planner.problem.scenario.load_scenario"' in page
    assert 'id="planner.refine.refine"' in page


# --------------------------------------------------------------------------- commands


def test_every_command_help_is_on_the_command_page(site):
    page = _page(site, "command")
    assert "usage: coopnav [-h] [--version]" in page
    for command in console.COMMANDS:
        assert f"usage: coopnav {command} " in page, command


# --------------------------------------------------------------------------- README


def _blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, re.S)


def test_the_readme_is_short_and_its_test_command_is_what_ci_runs():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 150
    first, second = _blocks(text, "bash")[0].strip().splitlines()
    assert first == "pip install -e . && coopnav plan"
    assert second == "pip install -e '.[test]' && python -m pytest"
    assert second in (ROOT / ".ci" / "run").read_text().splitlines()


@pytest.mark.slow
def test_the_readme_library_example_runs(capsys):
    (code,) = _blocks((ROOT / "README.md").read_text(encoding="utf-8"), "python")
    assert len(code.strip().splitlines()) <= 11  # ten lines and a blank one
    exec(compile(code, "README.md", "exec"), {})  # noqa: S102
    cost, metrics = capsys.readouterr().out.split(" ", 1)
    assert 0 < float(cost) and "'deadline_met': True" in metrics
