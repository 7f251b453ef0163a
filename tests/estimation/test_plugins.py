"""estimation.plugins.discover: entry points of installed packages, loaded once, one-line errors."""

import sys

import pytest

from estimation import plugins
from estimation.plugins import PluginError, discover


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """``install(group, entries, source)``: a package ``fake-parts`` declaring ``entries``."""

    def install(group: str, entries: dict[str, str], source: str) -> None:
        (tmp_path / "fake_parts.py").write_text(source)
        info = tmp_path / "fake_parts-1.0.dist-info"
        info.mkdir(exist_ok=True)
        (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-parts\nVersion: 1.0\n")
        lines = "".join(f"{k} = {v}\n" for k, v in entries.items())
        (info / "entry_points.txt").write_text(f"[{group}]\n{lines}")
        monkeypatch.syspath_prepend(str(tmp_path))
        monkeypatch.delitem(sys.modules, "fake_parts", raising=False)
        plugins.forget()

    yield install
    sys.modules.pop("fake_parts", None)
    plugins.forget()


def test_a_group_without_plugins_is_empty():
    plugins.forget()
    assert discover("coopnav.filters") == {}


def test_plugins_are_loaded_once_by_name(installed):
    installed("coopnav.costs", {"b": "fake_parts:B", "a": "fake_parts:A"},
              "LOADS = []\nLOADS.append(1)\nA, B = 'a', 'b'\n")  # fmt: skip
    assert discover("coopnav.costs") == {"a": "a", "b": "b"}
    assert list(discover("coopnav.costs")) == ["a", "b"]
    import fake_parts

    assert fake_parts.LOADS == [1]
    assert discover("coopnav.planners") == {}


def test_a_plugin_that_fails_to_import_is_one_line_naming_it(installed):
    installed("coopnav.sensors", {"compass": "fake_parts:Compass"}, "import no_such_module\n")
    with pytest.raises(PluginError) as err:
        discover("coopnav.sensors")
    assert str(err.value) == (
        "coopnav.sensors entry point 'compass' = 'fake_parts:Compass' of package 'fake-parts': "
        "fails to import (ModuleNotFoundError: No module named 'no_such_module')"
    )
    assert isinstance(err.value, ValueError)


def test_a_plugin_may_not_take_a_builtin_name(installed):
    installed("coopnav.models", {"unicycle": "fake_parts:M"}, "M = object()\n")
    with pytest.raises(PluginError) as err:
        discover("coopnav.models", reserved=("unicycle", "airplane"))
    assert str(err.value) == (
        "coopnav.models entry point 'unicycle' = 'fake_parts:M' of package 'fake-parts': "
        "'unicycle' is a built-in name"
    )
    assert "unicycle" in discover("coopnav.models")  # without reserved names it is found


def test_an_unknown_group_is_refused():
    with pytest.raises(ValueError, match=r"expected an entry-point group in \("):
        discover("coopnav.vehicles")
