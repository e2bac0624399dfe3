"""The documentation stays true: the CLI reference matches the parser, links resolve, the index is complete."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from workbench import cli_reference, plugins

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]
#: Stage documents being written by others; their links may dangle until they exist.
PENDING = ("gui.md", "stream.md")

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)[^)]*\)")  # [text](target "title") and ![alt](target)
FENCE = re.compile(r"^```.*?^```", re.S | re.M)


def links(page: Path) -> list[str]:
    """Link and image targets of a Markdown page, outside code blocks and inline code."""
    text = re.sub(r"`[^`\n]*`", "", FENCE.sub("", page.read_text()))
    return LINK.findall(text)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to dashes."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text())
    return {slug(h) for h in re.findall(r"^#{1,6}\s+(.+?)\s*#*$", text, flags=re.M)}


def test_cli_reference_is_up_to_date():
    expected = cli_reference.render()
    current = (DOCS / "cli.md").read_text() if (DOCS / "cli.md").exists() else ""
    assert current == expected, f"docs/cli.md is out of date: run {cli_reference.REGENERATE} to regenerate"


def test_cli_reference_covers_nested_commands_whatever_the_terminal(monkeypatch):
    from workbench.cli import build_parser

    monkeypatch.setenv("COLUMNS", "40")
    narrow = cli_reference.render(build_parser())
    monkeypatch.setenv("COLUMNS", "300")
    assert cli_reference.render(build_parser()) == narrow
    names = [c.name for c in cli_reference.commands(build_parser())]
    for name in ("workbench fit", "workbench bench fit", "workbench models info",
                 "workbench evaluate content-distance"):
        assert name in names and f"`{name}`" in narrow
    # Every argument of a command with defaults and choices is in its table.
    assert "| `--basis {extended,sfm}` | expression basis | `extended` | `extended`, `sfm` |" in narrow
    assert "| `-o, --output OUTPUT` | (required) Performance file to write (.npz) |" in narrow
    edit_usage = narrow.split("## `workbench edit`")[1].split("```")[1].strip().splitlines()
    assert len(edit_usage) > 1 and max(map(len, edit_usage)) <= cli_reference.USAGE_WIDTH  # wrapped at the fixed width


def test_cli_reference_check_mode(tmp_path, capsys):
    stale = tmp_path / "cli.md"
    stale.write_text("# old\n")
    assert cli_reference.main(["--check", str(stale)]) == 1
    assert "python -m workbench.cli_reference -o docs/cli.md" in capsys.readouterr().err
    assert cli_reference.main(["-o", str(stale)]) == 0
    assert cli_reference.main(["--check", str(stale)]) == 0


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page):
    broken = []
    for target in links(page):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            if dest.name in PENDING and dest.parent == DOCS:
                continue  # test_pending_stage_documents reports these
            broken.append(f"{target} (no file {dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest})")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target} (no heading with anchor #{anchor})")
    assert not broken, f"{page.relative_to(ROOT)} has broken links: " + "; ".join(broken)


@pytest.mark.parametrize("name", PENDING)
def test_pending_stage_documents(name):
    if not (DOCS / name).exists():
        pytest.skip(f"docs/{name} is not written yet (docs/README.md already links it)")
    assert f"({name})" in (DOCS / "README.md").read_text()


def test_index_links_every_document():
    linked = {Path(t.partition("#")[0]).name for t in links(DOCS / "README.md")}
    missing = sorted({p.name for p in DOCS.glob("*.md")} - linked - {"README.md"})
    assert not missing, f"docs/README.md does not link {', '.join(missing)}"
    for stage in ("fitting.md", "sketch.md", "transfer.md", "render.md", "contours.md", "formats.md", "cli.md",
                  "plugins.md", "design.md", "benchmarks.md") + PENDING:
        assert stage in linked
    assert "docs/README.md" in {t.partition("#")[0] for t in links(ROOT / "README.md")}


def test_plugin_guide_covers_every_group():
    guide = (DOCS / "plugins.md").read_text()
    for group in plugins.GROUPS:
        assert re.search(rf"^## .*\(`{re.escape(group)}`\)$", guide, re.M), f"docs/plugins.md has no section on {group}"
        for name in plugins.available(group):
            assert f"`{name}`" in guide, f"docs/plugins.md does not mention the installed {group} plugin {name}"


def test_benchmarks_state_the_machine():
    text = (DOCS / "benchmarks.md").read_text()
    machine = text.split("## Machine", 1)[1].split("\n## ", 1)[0]
    for fact in ("CPU", "cores", "memory", "Python"):
        assert fact in machine, f"docs/benchmarks.md's Machine section does not state the {fact}"
