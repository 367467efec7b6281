"""The README and the docs hold together (issue 30): every relative link of README.md and
docs/*.md points at a file that exists, the README's command table shows only commands its
tested shell blocks run (tests/test_readme.py runs those), and the README stays a short page
for users: at most 250 lines, the Python API within its first 120, the Quickstart's two
commands as CI runs them, its figure small."""
from __future__ import annotations

import re

import pytest

from conftest import ROOT
from test_readme import readme_commands

README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
# [text](target) and ![alt](target); the target up to a space (a title) or the closing bracket
LINK = re.compile(r"!?\[[^\]]*\]\(\s*([^)\s]+)[^)]*\)")
QUICKSTART = (
    'python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/olap solve',
    'python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/python -m pytest -q',
)


def links(text: str) -> list:
    """The link targets of a markdown ``text`` outside code blocks and code spans."""
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    text = re.sub(r"`[^`\n]*`", "", text)
    return LINK.findall(text)


def relative(target: str) -> bool:
    return not re.match(r"^[a-z][a-z0-9+.-]*:", target) and not target.startswith("#")


def test_the_link_reader_finds_links_and_skips_code():
    text = ("see [a](docs/a.md) and ![fig](img/x.png \"title\"), [web](https://x.org), "
            "[here](#top)\n`[not](a link)`\n```text\n[nor](this.md)\n```\n")
    assert links(text) == ["docs/a.md", "img/x.png", "https://x.org", "#top"]
    assert [t for t in links(text) if relative(t)] == ["docs/a.md", "img/x.png"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    text = page.read_text(encoding="utf-8")
    missing = []
    for target in links(text):
        if not relative(target):
            continue
        path = (page.parent / target.split("#", 1)[0]).resolve()
        if not path.exists():
            missing.append(target)
    assert not missing, f"{page.relative_to(ROOT)}: links to missing files: {missing}"


def test_the_readme_is_a_short_page_for_users():
    text = README.read_text(encoding="utf-8")
    lines = text.splitlines()
    assert len(lines) <= 250, len(lines)
    first_api = next(k for k, line in enumerate(lines, 1) if line.startswith("```python"))
    assert first_api <= 120, first_api
    blocks = re.findall(r"^```sh\n(.*?)^```", text, flags=re.S | re.M)
    assert blocks and tuple(blocks[0].splitlines()) == QUICKSTART
    figures = [t for t in links(text) if t.endswith(".png")]
    assert figures, "the README shows a figure"
    for fig in figures:
        assert (ROOT / fig).stat().st_size < 200_000, fig


def test_the_readme_command_table_shows_tested_commands():
    """Each example of the README's command table (its third column) is a command of its
    ```sh blocks, which tests/test_readme.py runs; every row has one."""
    text = README.read_text(encoding="utf-8")
    tested = [" ".join(c) for c in readme_commands(text)]
    rows = [line for line in text.splitlines() if re.match(r"^\| `olap [a-z]+` \|", line)]
    assert len(rows) >= 9, rows
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        example = re.fullmatch(r"`olap (.+)`", cells[2])
        assert example, row
        assert example.group(1) in tested, f"not in the README's sh blocks: {cells[2]}"
