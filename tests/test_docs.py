"""The front door stays a front door, and no link in the README or docs/ leads nowhere."""

import re

import pytest

from conftest import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: a Markdown link or image whose target is not a URL or an anchor: ](target) or ](target "t")
LINK = re.compile(r"\]\((?!https?://|#|mailto:)([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def test_the_readme_is_at_most_about_10_kb():
    assert (ROOT / "README.md").stat().st_size <= 10 * 1024


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_local_link_resolves(page):
    text = page.read_text()
    targets = LINK.findall(text)
    missing = [t for t in targets if not (page.parent / t.split("#")[0]).exists()]
    assert not missing, f"{page.name}: links to nothing: {missing}"


def test_every_docs_page_is_linked_from_the_readme_or_another_page():
    linked = {(p.parent / t.split("#")[0]).resolve() for p in PAGES for t in LINK.findall(p.read_text())}
    orphans = [p.name for p in PAGES[1:] if p.resolve() not in linked]
    assert not orphans, f"pages no link leads to: {orphans}"


def test_the_link_pattern_finds_links_and_skips_urls():
    found = LINK.findall('[a](docs/x.md) ![b](y.png "t") [c](https://rerun.io) [d](#top)')
    assert found == ["docs/x.md", "y.png"]


def _make():
    import importlib.util

    spec = importlib.util.spec_from_file_location("docs_make", ROOT / "docs" / "make.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_numbers_the_docs_quote_are_those_of_a_fresh_run():
    """Every generated block (the paper run's output, the scenario table, the arms' numbers,
    the scenario field reference from the schema)
    equals what `python docs/make.py` computes now: rerun it when a change moves a number."""
    assert _make().stale() == []


def test_the_check_sees_a_stale_number(tmp_path, monkeypatch):
    make = _make()
    page = tmp_path / "page.md"
    page.write_text("<!-- make.py: t -->\nold\n<!-- /make.py -->\n")
    monkeypatch.setattr(make, "ROOT", tmp_path)
    monkeypatch.setattr(make, "BLOCKS", {"t": (("page.md",), lambda: "new\n")})
    assert make.stale() == ["page.md: block t is stale"]
    make.write_blocks()
    assert make.stale() == [] and page.read_text() == "<!-- make.py: t -->\nnew\n<!-- /make.py -->\n"
