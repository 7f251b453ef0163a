"""Build the example plug-in's wheel offline, from its own ``pyproject.toml``.

pip installs a wheel without any build backend; building one with setuptools
needs the ``wheel`` package on older setuptools, which an offline machine may
not have.  So the fixture writes the wheel itself (a zip with the dist-info
files of PEP 427 and PEP 566), taking the name, version, modules and entry
points from the plug-in's ``pyproject.toml``, and pip installs it.
"""

import base64
import hashlib
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

PLUGIN = Path(__file__).parent / "coopnav_beeline"
SENSOR_PLUGIN = Path(__file__).parent / "coopnav_shoreline"


def _record_line(name: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{name},sha256={digest},{len(data)}"


def build_wheel(source: Path, out: Path) -> Path:
    """The pure-Python wheel of ``source`` (``py-modules`` and entry points of its pyproject)."""
    meta = tomllib.loads((source / "pyproject.toml").read_text())
    project = meta["project"]
    name, version = project["name"], project["version"]
    dist = f"{name.replace('-', '_')}-{version}"
    files = {
        f"{m}.py": (source / f"{m}.py").read_bytes()
        for m in meta["tool"]["setuptools"]["py-modules"]
    }
    points = "".join(
        f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in entries.items()) + "\n"
        for group, entries in project.get("entry-points", {}).items()
    )
    files[f"{dist}.dist-info/METADATA"] = (
        f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n".encode()
    )
    files[f"{dist}.dist-info/WHEEL"] = (
        b"Wheel-Version: 1.0\nGenerator: coopnav-tests\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
    )
    files[f"{dist}.dist-info/entry_points.txt"] = points.encode()
    record = [_record_line(k, v) for k, v in files.items()] + [f"{dist}.dist-info/RECORD,,"]
    files[f"{dist}.dist-info/RECORD"] = ("\n".join(record) + "\n").encode()
    wheel = out / f"{dist}-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as z:
        for k, v in files.items():
            z.writestr(k, v)
    return wheel


def _install(source: Path, tmp: Path) -> Path:
    wheel = build_wheel(source, tmp)
    site = tmp / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
         "--disable-pip-version-check", "--target", str(site), str(wheel)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return site


@pytest.fixture(scope="session")
def plugin_site(tmp_path_factory) -> Path:
    """A directory where pip installed the example plug-in (put it on a subprocess's path)."""
    return _install(PLUGIN, tmp_path_factory.mktemp("plugin"))


@pytest.fixture(scope="session")
def sensor_plugin_site(tmp_path_factory) -> Path:
    """A directory where pip installed the example sensor-kind plug-in."""
    return _install(SENSOR_PLUGIN, tmp_path_factory.mktemp("sensor-plugin"))
