"""The documentation's measured catalog table (docs/catalog.md), read back by the tests that
guard its figures."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_table(marker: str = "at the default floor\nfriction 0.3:\n") -> dict[str, dict]:
    """docs/catalog.md's table at the default friction: robot -> {column: text}."""
    text = (ROOT / "docs" / "catalog.md").read_text()
    block = text[text.index(marker):].split("```")[1].strip().splitlines()
    head = block[0].split()
    return {row.split()[0]: dict(zip(head, row.split(), strict=True)) for row in block[1:]}


README = readme_table()
