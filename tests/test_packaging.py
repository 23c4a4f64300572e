"""pyproject.toml: what an installed package carries."""

import tomllib
from importlib import resources
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _project():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_license_is_an_spdx_string():
    # the table form (license = { text = ... }) is deprecated: setuptools warns on install
    assert _project()["project"]["license"] == "MIT"


def test_resources_are_package_data():
    tool = _project()["tool"]["setuptools"]
    assert "resources*" in tool["packages"]["find"]["include"]
    patterns = tool["package-data"]["resources"]
    shipped = [p for p in (ROOT / "resources").iterdir() if p.is_file() and p.suffix != ".py"]
    assert shipped
    for path in shipped:
        assert any(path.match(pattern) for pattern in patterns), path.name
        assert resources.files("resources").joinpath(path.name).is_file()
