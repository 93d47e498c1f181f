"""The README and docs/: every code block marked runnable runs as written, the README stays a
guide (about 250 lines at most), and every link between the pages lands."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUNNABLE = re.compile(r"<!-- runnable -->\n```python\n(.*?)```", re.S)


def _blocks():
    return [(p.relative_to(ROOT).as_posix(), k, code) for p in PAGES
            for k, code in enumerate(RUNNABLE.findall(p.read_text()))]


def test_the_readme_has_a_runnable_example():
    assert any(page == "README.md" for page, _, _ in _blocks())


@pytest.mark.parametrize("page, k, code", _blocks(), ids=lambda x: str(x)[:20])
def test_a_runnable_block_runs_as_written(page, k, code, tmp_path):
    script = tmp_path / "block.py"
    script.write_text(code)
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert r.returncode == 0, f"{page} block {k}:\n{r.stderr[-2000:]}"
    assert r.stdout.strip()  # it prints what it claims to show


def test_the_readme_is_a_guide_not_a_notebook():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 260


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_links_between_pages_land(page):
    text = page.read_text()
    for target in re.findall(r"\]\(([^)#\s]+\.md)(?:#[^)]*)?\)", text):
        assert (page.parent / target).resolve().exists(), f"{page.name} -> {target}"
    for anchor in re.findall(r"\]\(#([^)]+)\)", text):
        slugs = {re.sub(r"[^\w\- ]", "", h).strip().lower().replace(" ", "-")
                 for h in re.findall(r"(?m)^#+ (.*)$", text)}
        assert anchor in slugs, f"{page.name} -> #{anchor}"
