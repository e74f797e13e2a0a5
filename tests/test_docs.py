"""The README and the documentation site (``mkdocs.yml``, ``docs/``) hold together.

The README stays short and keeps the quick start that ``.ci/run`` runs; every page is in the nav;
every relative link and anchor resolves; a table of measured numbers has one home, in the docs.
The fast tests read the files only; the slow one builds the site with ``mkdocs build --strict``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import unicodedata
from pathlib import Path

import pytest
import yaml

from .conftest import REPO

README = REPO / "README.md"
DOCS = REPO / "docs"
MAX_README_LINES = 250
QUICK_START = [
    'python3 -m venv .venv && .venv/bin/pip install -e ".[dev]" && .venv/bin/kinid identify '
    "--robot models/hand.urdf --data models/hand_demo.npz --reg vae",
    ".venv/bin/python -m pytest",
]

FENCE = re.compile(r"^ *```.*?^ *```[^\n]*$", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[[^\]\n]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
HEADING = re.compile(r"^(#{1,6}) +(.+?) *#*$", re.M)
SNIPPET = re.compile(r'^--8<-- "([^":]+)(?::([\w-]+))?"$', re.M)


def _pages() -> list[Path]:
    return sorted(DOCS.rglob("*.md"))


def _prose(text: str) -> str:
    """The text without fenced code blocks and inline code (links there are not links)."""
    return INLINE_CODE.sub("", FENCE.sub("", text))


def _slug(heading: str) -> str:
    """The anchor Python-Markdown's toc gives a heading (the rendered text, slugified)."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link's text
    text = text.replace("`", "").replace("*", "")  # code spans and bold keep their text
    text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def _anchors(text: str) -> set[str]:
    """Every heading's anchor; a repeated one gets ``_1``, ``_2``... as in Python-Markdown."""
    seen: set[str] = set()
    for _, heading in HEADING.findall(FENCE.sub("", text)):
        slug = base = _slug(heading)
        number = 0
        while slug in seen:
            number += 1
            slug = f"{base}_{number}"
        seen.add(slug)
    return seen


def _section(text: str, name: str) -> str:
    """The ``--8<-- [start:NAME]`` ... ``[end:NAME]`` section of a file (pymdownx.snippets)."""
    found = re.search(
        rf"--8<-- \[start:{name}\][^\n]*\n(.*?)\n[^\n]*--8<-- \[end:{name}\]", text, re.S
    )
    assert found, f"no snippet section {name!r}"
    return found.group(1)


def _expanded(page: Path) -> str:
    """A docs page with its snippets (``--8<-- "FILE:SECTION"``, paths from the repository) in."""
    text = page.read_text()

    def include(match: re.Match[str]) -> str:
        source = (REPO / match.group(1)).read_text()
        return _section(source, match.group(2)) if match.group(2) else source

    return SNIPPET.sub(include, text)


def broken_links(page: Path, text: str) -> list[str]:
    """The relative links of ``text`` (the content of ``page``) whose file or anchor is missing."""
    broken = []
    for target in LINK.findall(_prose(text)):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        where = (page.parent / path).resolve() if path else page
        if not where.is_file():
            broken.append(f"{target} (no file {where})")
        elif anchor and (where.suffix != ".md" or anchor not in _anchors(where.read_text())):
            broken.append(f"{target} (no heading #{anchor} in {where.name})")
    return broken


def _nav_files(entries) -> list[str]:
    files = []
    for entry in entries:
        value = next(iter(entry.values())) if isinstance(entry, dict) else entry
        files += _nav_files(value) if isinstance(value, list) else [value]
    return files


def _number_rows(text: str) -> set[str]:
    """The table rows with a digit in them, whitespace-normalised (separator rows left out)."""
    rows = set()
    for line in FENCE.sub("", text).splitlines():
        line = line.strip()
        if line.startswith("|") and re.search(r"\d", line) and not re.fullmatch(r"[|:\- ]+", line):
            rows.add(re.sub(r"\s+", " ", line))
    return rows


# ------------------------------------------------------------------------------------ the README


def test_the_readme_is_short():
    lines = len(README.read_text().splitlines())
    assert lines <= MAX_README_LINES, f"README.md has {lines} lines (at most {MAX_README_LINES})"


def test_the_quick_start_is_the_two_commands_ci_runs():
    text = README.read_text()
    quick = re.search(r"^## Quick start\n(.*?)(?=^## )", text, re.S | re.M)
    assert quick, "README.md has no '## Quick start' section"
    block = re.search(r"```bash\n(.*?)```", quick.group(1), re.S)
    assert block, "the quick start has no bash block"
    assert block.group(1).splitlines() == QUICK_START
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    commands = [line for line in ci if line.strip() and not line.lstrip().startswith("#")]
    assert QUICK_START[0] in commands and QUICK_START[1] in commands, ".ci/run changed them"
    assert commands.index(QUICK_START[0]) + 1 == commands.index(QUICK_START[1])
    assert ".venv/bin/mkdocs build --strict" in commands


def test_no_table_of_numbers_is_in_the_readme_and_a_docs_page():
    readme = _number_rows(README.read_text())
    for page in _pages():
        twice = readme & _number_rows(page.read_text())
        assert not twice, f"README.md repeats rows of {page.relative_to(REPO)}: {sorted(twice)}"


# ------------------------------------------------------------------------------------ the site


def test_every_page_is_in_the_nav_and_every_nav_entry_exists():
    config = yaml.safe_load((REPO / "mkdocs.yml").read_text())
    assert config.get("docs_dir", "docs") == "docs"
    nav = _nav_files(config["nav"])
    assert len(nav) == len(set(nav)), "a page is in the nav twice"
    missing = [entry for entry in nav if not (DOCS / entry).is_file()]
    assert not missing, f"nav entries without a file: {missing}"
    pages = {page.relative_to(DOCS).as_posix() for page in _pages()}
    assert not pages - set(nav), f"pages not in mkdocs.yml's nav: {sorted(pages - set(nav))}"


def test_the_strict_build_checks_links_and_anchors():
    config = yaml.safe_load((REPO / "mkdocs.yml").read_text())
    assert config["strict"] is True
    links = config["validation"]["links"]
    assert {links[key] for key in ("not_found", "anchors", "unrecognized_links")} == {"warn"}


@pytest.mark.parametrize("page", [README, *_pages()], ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_relative_link_resolves(page: Path):
    text = _expanded(page) if page.is_relative_to(DOCS) else page.read_text()
    assert not broken_links(page, text)


def test_the_home_page_takes_its_text_from_the_readme():
    home = (DOCS / "index.md").read_text()
    sections = [name for _, name in SNIPPET.findall(home)]
    assert {"intro", "install", "quickstart"} <= set(sections)
    readme = README.read_text()
    assert QUICK_START[0] in _section(readme, "quickstart")


def test_the_api_page_documents_modules_that_exist():
    modules = re.findall(r"^::: ([\w.]+)$", (DOCS / "api.md").read_text(), re.M)
    assert "kinid.hookspecs" in modules
    for module in modules:
        path = REPO / Path(*module.split("."))
        assert path.with_suffix(".py").is_file() or (path / "__init__.py").is_file(), module


# ------------------------------------------------------------------------------------ the checks


def test_the_link_check_finds_a_missing_file_and_a_missing_anchor():
    page = DOCS / "guide" / "identify.md"
    text = "[a](../method.md) [b](../nope.md) [c](../method.md#nope) [d](#encoders) `[e](x.md)`"
    assert broken_links(page, text) == [
        f"../nope.md (no file {DOCS / 'nope.md'})",
        "../method.md#nope (no heading #nope in method.md)",
    ]


def test_anchors_are_python_markdowns():
    text = "# Speed (`benchmarks/bench_speed.py`)\n## The paper's Table I\n## Notes\n## Notes\n"
    assert _anchors(text) == {
        "speed-benchmarksbench_speedpy",
        "the-papers-table-i",
        "notes",
        "notes_1",
    }


@pytest.mark.slow
def test_the_site_builds_strict(tmp_path: Path):
    """``mkdocs build --strict`` (about 5-7 s): broken links, anchors, snippets or API modules."""
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "index.html").is_file() and (tmp_path / "api" / "index.html").is_file()
