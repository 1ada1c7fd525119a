"""The README and docs/*.md point only at files that exist in the repository, and never
outside it (the repository stands alone: no link to ../shared or to a machine's path)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# a Markdown link or image target: [text](target) / ![alt](target)
LINK = re.compile(r"\]\(([^)\s]+)\)")
# a repository path written as code: `docs/MODEL.md`, `examples/observer.toml`, `tests/physics/`
CODE_PATH = re.compile(r"`((?:\.ci|benchmarks|docs|examples|robustpiezo|tests)/[\w./-]*)`")


def _targets(doc: Path) -> list[tuple[int, str]]:
    out = []
    for n, line in enumerate(doc.read_text().splitlines(), 1):
        out += [(n, t) for t in LINK.findall(line)]
    return out


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_link_resolves_inside_the_repository(doc):
    bad = []
    for n, target in _targets(doc):
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # a web address or an anchor of this page
        path = (doc.parent / target.split("#")[0]).resolve()
        if not path.exists() or ROOT not in (path, *path.parents):
            bad.append(f"{doc.name}:{n}: {target}")
    assert not bad, bad


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_repository_path_named_exists(doc):
    missing = []
    for n, line in enumerate(doc.read_text().splitlines(), 1):
        for rel in CODE_PATH.findall(line):
            if "*" not in rel and not (ROOT / rel.rstrip(".")).exists():
                missing.append(f"{doc.name}:{n}: {rel}")
    assert not missing, missing


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_nothing_points_outside_the_repository(doc):
    text = doc.read_text()
    assert "../shared" not in text and "/work/" not in text, doc.name


def test_architecture_names_every_module_and_only_real_ones():
    # docs/ARCHITECTURE.md is the newcomer's map: each module of the package is in it,
    # and each module path it names (relative to robustpiezo/) exists
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text()
    package = ROOT / "robustpiezo"
    modules = [p.relative_to(package).as_posix() for p in sorted(package.rglob("*.py")) if "__pycache__" not in p.parts]
    unnamed = [m for m in modules if m.endswith("__init__.py") is False and Path(m).stem not in text]
    assert not unnamed, f"modules missing from docs/ARCHITECTURE.md: {unnamed}"
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    named = {m for row in rows for m in re.findall(r"`([\w/]+\.py|[\w]+/)`", row.split("|")[2])}
    assert len(named) > 20, named
    missing = sorted(m for m in named if not (package / m).exists())
    assert not missing, f"docs/ARCHITECTURE.md names modules that do not exist: {missing}"
