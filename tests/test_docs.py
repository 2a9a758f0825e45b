"""The documentation speaks of the project alone and says what is true of it: no numbered work
periods or issue numbers anywhere in the tree; every relative link and anchor resolves; every
script and command the README and docs name exists; every generated table names the command
that makes it and is filled; the README and the estimation reference stay readable in length."""

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import update_docs  # noqa: E402

SKIP_DIRS = {".git", "runs", "build", "dist", "__pycache__", ".pytest_cache", "node_modules"}
HISTORY = re.compile(r"\b(session|issue)s? \d+", re.I)


def _tree(*suffixes):
    for p in ROOT.rglob("*"):
        if p.suffix in suffixes and p.is_file() and not (set(p.relative_to(ROOT).parts) & SKIP_DIRS) \
                and "venv" not in p.relative_to(ROOT).parts[0]:
            yield p


def _pages():
    return [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md")),
            *sorted((ROOT / "scenarios").rglob("*.md"))]


def test_no_numbered_work_periods_or_issue_numbers_anywhere():
    hits = [f"{p.relative_to(ROOT)}:{n}: {line.strip()[:80]}" for p in _tree(".md", ".py", ".toml")
            for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if HISTORY.search(line)]
    assert hits == []


def test_the_checker_finds_history_where_it_is():
    assert HISTORY.search("as measured in sess" + "ion 12") and HISTORY.search("Iss" + "ue 4's targets")
    assert not HISTORY.search("a session of flights") and not HISTORY.search("no issues here")


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(page: Path) -> set:
    return {_slug(m[1]) for m in re.finditer(r"^#+\s+(.+)$", page.read_text(), re.M)}


def test_every_relative_link_and_anchor_resolves():
    bad = []
    for page in _pages():
        text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+://|mailto:", target):
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            if not dest.exists():
                bad.append(f"{page.relative_to(ROOT)}: {target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                bad.append(f"{page.relative_to(ROOT)}: {target} (no such heading)")
    assert bad == []


def _commands():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    from groundstation.cli import build_parser
    sub = next(a for a in build_parser()._actions if getattr(a, "choices", None) and "run" in a.choices)
    return set(scripts), set(sub.choices)


def test_every_script_and_command_the_docs_name_exists():
    programs, gcs = _commands()
    bad = []
    for page in _pages():
        text = page.read_text()
        for script in set(re.findall(r"scripts/([\w]+\.py)", text)):
            if not (ROOT / "scripts" / script).exists():
                bad.append(f"{page.relative_to(ROOT)}: scripts/{script}")
        for prog in set(re.findall(r"\b(zagi-[a-z]+)\b", text)):
            if prog not in programs and prog not in ("zagi-e1",):
                bad.append(f"{page.relative_to(ROOT)}: {prog}")
        for sub in set(re.findall(r"zagi-gcs (?:--json )?([a-z]+)\b", text)):
            if sub not in gcs:
                bad.append(f"{page.relative_to(ROOT)}: zagi-gcs {sub}")
    assert bad == []


def test_every_generated_block_names_an_existing_command_and_is_filled():
    found = update_docs.blocks()
    assert len(found) >= 8
    programs, _ = _commands()
    for page, name, cmd, body in found:
        word = cmd.split()
        if word[0] == "python":
            assert (ROOT / word[1]).exists(), (page, name, cmd)
        else:
            assert word[0] in programs, (page, name, cmd)
        assert body.startswith("*") and "|" in body, (page.name, name, "empty: run scripts/update_docs.py")
    names = [n for _, n, _, _ in found]
    commands = {}
    for _, n, c, _ in found:                      # one name, one command (the README shares the docs' tables)
        assert commands.setdefault(n, c) == c, n
    assert set(names) >= {"fault-matrix", "fault-free", "speed", "bench-estimation", "params-estimation"}


@pytest.mark.parametrize("block", sorted({b[1] for b in update_docs.blocks() if b[1].startswith(update_docs.UNDATED)}))
def test_regenerating_a_table_changes_nothing_but_its_figures(block):
    """A table computed from the code alone (the parameters, the model's linearisation) is
    deterministic: regenerated, it is what the page holds, byte for byte."""
    page, name, cmd, body = next(b for b in update_docs.blocks() if b[1] == block)
    out = subprocess.run(cmd, shell=True, cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert update_docs.render(name, cmd, out, 0.0) == body


@pytest.mark.parametrize("page, limit", [("README.md", 150), ("docs/estimation.md", 600)])
def test_the_front_door_and_the_estimation_reference_stay_readable(page, limit):
    assert len((ROOT / page).read_text().splitlines()) <= limit
