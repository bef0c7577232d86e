"""The documentation site builds with warnings as errors, and every page is in the nav."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
CONFIG = ROOT / "mkdocs.yml"

mkdocs = pytest.importorskip("mkdocs", reason="mkdocs is in the 'test' extra")
yaml = pytest.importorskip("yaml")


def _nav_pages(nav) -> list[str]:
    """All page paths in a (nested) mkdocs nav."""
    out: list[str] = []
    if isinstance(nav, str):
        out.append(nav)
    elif isinstance(nav, list):
        for item in nav:
            out.extend(_nav_pages(item))
    elif isinstance(nav, dict):
        for value in nav.values():
            out.extend(_nav_pages(value))
    return out


def _load_config() -> dict:
    # mkdocs.yml may use !ENV / !!python tags; only the plain keys are needed here
    class Loader(yaml.SafeLoader):
        pass

    Loader.add_multi_constructor("", lambda loader, suffix, node: None)
    return yaml.load(CONFIG.read_text(encoding="utf-8"), Loader=Loader)


def test_every_page_is_in_the_nav():
    pages = set(_nav_pages(_load_config()["nav"]))
    on_disk = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert on_disk - pages == set(), f"pages missing from mkdocs.yml nav: {sorted(on_disk - pages)}"
    assert pages - on_disk == set(), f"nav entries without a page: {sorted(pages - on_disk)}"


def test_site_builds_strict(tmp_path):
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(CONFIG),
                           "--site-dir", str(site)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stdout}\n{proc.stderr}"
    assert (site / "index.html").is_file()
    for page in _nav_pages(_load_config()["nav"]):
        stem = Path(page).with_suffix("")
        html = site / ("index.html" if stem.name == "index" else stem / "index.html")
        assert html.is_file(), f"{page} was not rendered ({html})"
    shutil.rmtree(site, ignore_errors=True)
