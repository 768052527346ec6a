"""The documentation's local links and images point at files that exist in the tree."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = sorted([ROOT / "README.md", *ROOT.glob("docs/*.md"), *ROOT.glob("models/*/README.md")])
# [text](target) and ![alt](target); a target with a scheme or a bare anchor is not a file.
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _local_targets(doc: Path) -> list[str]:
    targets = [m.group(1).split("#", 1)[0] for m in LINK.finditer(doc.read_text())]
    return [t for t in targets if t and not re.match(r"[a-z]+:", t)]


def test_the_documents_are_found() -> None:
    assert ROOT / "README.md" in DOCS and ROOT / "docs" / "errata.md" in DOCS


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_local_links_resolve(doc: Path) -> None:
    missing = [t for t in _local_targets(doc) if not (doc.parent / t).exists()]
    assert not missing, f"{doc.relative_to(ROOT)} links to missing files: {missing}"


def test_the_readme_shows_the_campaign_figures() -> None:
    images = [t for t in _local_targets(ROOT / "README.md") if t.endswith(".png")]
    assert {Path(t).name for t in images} >= {
        "lock_sweep_fault_tolerance_map.png",
        "lock_sweep_distributions.png",
    }
