"""The repository stands alone: no file in it points to a path outside it (a clone has only
the repository), and the documents it points to instead exist."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SKIP_SUFFIXES = {".png", ".gif", ".pdf", ".svg", ".rrd", ".npz", ".lock"}
# Spelled in pieces so that this file does not match itself.
OUTSIDE = re.compile(
    "|".join([r"\.\./" + "shared", "/work/" + "shared", "MODEL" + r"\.md", "SCENARIO" + r"\.md"])
)


def repository_files() -> list[Path]:
    """Every file git tracks or would track (untracked but not ignored) in the checkout."""
    out = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split("\n")
    return [ROOT / name for name in out if name and (ROOT / name).is_file()]


def test_the_file_list_is_the_repository():
    files = {p.relative_to(ROOT).as_posix() for p in repository_files()}
    assert {"README.md", "Makefile", "pyproject.toml", "uv.lock", "docs/model.md"} <= files
    assert not any(name.startswith(".venv") for name in files)


def test_no_file_points_outside_the_repository():
    hits = []
    for path in repository_files():
        if path.suffix in SKIP_SUFFIXES:
            continue
        text = path.read_text(errors="replace")
        for n, line in enumerate(text.splitlines(), 1):
            if OUTSIDE.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert hits == []


def test_the_docs_links_resolve():
    """Every relative Markdown link in README.md and docs/ names a file of the repository."""
    broken = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" in target or target.startswith("mailto:"):
                continue
            if not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)}: {target}")
    assert broken == []
