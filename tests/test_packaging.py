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


def _relative_links(markdown: str) -> list[str]:
    """Targets of the Markdown links and images in a text that point into the repository."""
    import re

    targets = re.findall(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)", markdown)
    return [t for t in targets if not re.match(r"[a-z][a-z0-9+.-]*:", t) and not t.startswith("#")]


def _anchors(markdown: str) -> set[str]:
    """The anchors GitHub gives a document's headings (lower case, punctuation dropped)."""
    import re

    headings = re.findall(r"^#+\s+(.+?)\s*$", markdown, flags=re.MULTILINE)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in headings}


def test_relative_links_in_the_documents_resolve():
    documents = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
    assert len(documents) > 2
    broken = []
    for document in documents:
        for link in _relative_links(document.read_text(encoding="utf-8")):
            target, _, anchor = link.partition("#")
            path = (document.parent / target).resolve()
            if not path.exists():
                broken.append(f"{document.relative_to(ROOT)}: {link}")
            elif anchor and anchor not in _anchors(path.read_text(encoding="utf-8")):
                broken.append(f"{document.relative_to(ROOT)}: {link} (no such heading)")
    assert not broken, broken


def test_the_link_check_sees_broken_links():
    links = _relative_links("![a](docs/x.png) [b](../y.md#z) [c](https://e.org) [d](#top)")
    assert links == ["docs/x.png", "../y.md#z"]
    assert _anchors("# Top\n## The bump's sign (model)\ntext # not a heading") == {
        "top", "the-bumps-sign-model"}
