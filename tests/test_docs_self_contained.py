"""The project documents itself: nothing points at files outside the repository, and the docs'
relative links resolve.

Developer notes outside the repository are not shipped, so a citation of them (a path into a
sibling folder, a section of a notes file) is a dead end for every user. Public sources are cited
by name (paper, repository, file, commit) and the project's own pages by their path in docs/.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCANNED = ("README.md", "CHANGELOG.md", "pyproject.toml", "docs", "morlbench", "algorithms", "envs", "reports",
           "sweeps", "benchmarks", "tests", ".ci")
SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".sh", ".yml", ".yaml", ".json", ""}

# The patterns of what counts as pointing outside (this file is not scanned: it holds examples).
_OUTSIDE = [
    "shared" "/",
    r"\.\." "/shared",
    r"\.md" " §",
    r"baselines" r"\.md",
    r"morl-fb" r"\.md",
    r"evaluation" r"\.md",
    r"environments" r"\.md",
    r"ecosystem" r"\.md",
    r"DESIGN" r"(\.md)? ?§",
    r"DESIGN" r"\.md",
    r"STYLE" r"(\.md| §| principle)",
]
OUTSIDE = re.compile("|".join(f"(?:{p})" for p in _OUTSIDE))
#: A path ending in ``reference/…`` is fine only when it exists in the repository.
REFERENCE_PATH = re.compile(r"[\w./-]*" "reference" r"/[\w./-]*")


def _files() -> list[Path]:
    out = []
    for name in SCANNED:
        path = ROOT / name
        if path.is_file():
            out.append(path)
        elif path.is_dir():
            out += [p for p in sorted(path.rglob("*")) if p.is_file() and "__pycache__" not in p.parts
                    and p.suffix in SUFFIXES and p.stat().st_size < 2_000_000]
    return out


def _text(path: Path) -> str | None:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        return None


def outside_references(text: str) -> list[str]:
    """The fragments of ``text`` that cite files outside the repository."""
    hits = [m.group(0) for m in OUTSIDE.finditer(text)]
    for m in REFERENCE_PATH.finditer(text):
        token = m.group(0).strip("./")
        if not (ROOT / token).exists():
            hits.append(m.group(0))
    return hits


def test_the_checker_catches_what_it_should():
    cites = ["see " + "shared" "/reference/x.md", "(baselines" ".md §3.4)", "DESIGN" " §1", "STYLE" " principle 9",
             "morl-fb" ".md §11", "`reference" "/evaluation" ".md`", "../" "shared/paper"]
    for text in cites:
        assert outside_references(text), text
    assert outside_references("docs/metrics.md, github.com/rl-bandits-lab/MORL-FB, paper §4") == []


def test_no_file_of_the_project_points_outside_the_repository():
    problems = []
    for path in _files():
        if path == Path(__file__).resolve():  # its own examples of what is caught
            continue
        text = _text(path)
        if text is None:
            continue
        for lineno, line in enumerate(text.splitlines(), 1):
            for hit in outside_references(line):
                problems.append(f"{path.relative_to(ROOT)}:{lineno}: {hit!r}")
    assert not problems, "references to files outside the repository:\n" + "\n".join(problems)


def test_cli_texts_point_nowhere_outside():
    from morlbench.cli import list as listcmd

    rows, _, _ = listcmd._algos()
    for name, _, description in rows:
        assert not outside_references(description), (name, description)


LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


@pytest.mark.parametrize("page", ["README.md", *sorted(p.name for p in (ROOT / "docs").glob("*.md"))])
def test_relative_links_resolve(page):
    path = ROOT / page if page == "README.md" else ROOT / "docs" / page
    for target in LINK.findall(path.read_text(encoding="utf-8")):
        if re.match(r"^[a-z]+://|^#|^mailto:", target):
            continue
        resolved = (path.parent / target.split("#", 1)[0]).resolve()
        assert resolved.exists(), f"{page}: broken link {target}"
        assert ROOT in resolved.parents or resolved == ROOT, f"{page}: link {target} leaves the repository"


def test_docs_cover_protocol_metrics_and_algorithms():
    pages = {p.name for p in (ROOT / "docs").glob("*.md")}
    assert {"protocol.md", "metrics.md", "algorithms.md"} <= pages
    metrics = (ROOT / "docs" / "metrics.md").read_text(encoding="utf-8")
    for name in ("UT", "EUM", "HV", "ED(A, B)", "CVaR", "IGD", "MUL", "Normalised UT", "IQM"):
        assert name in metrics, name
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for page in ("docs/protocol.md", "docs/metrics.md", "docs/algorithms.md"):
        assert f"]({page})" in readme, f"the README links {page}"
