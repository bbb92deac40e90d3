"""The manual (docs/, MkDocs) builds without warnings, its API reference from the docstrings."""
import subprocess
import sys

from paths import REPO


def test_manual_builds_strict(tmp_path):
    """``mkdocs build --strict``: a broken link, a page missing from the nav or an API reference
    that names a module that does not exist fails the build."""
    site = tmp_path / "site"
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    reference = (site / "reference" / "index.html").read_text()
    assert "load_model" in reference and "build_system" in reference     # docstrings reached the page
    for page in ("masts", "workflow", "scenarios", "export", "model", "performance"):
        assert (site / page / "index.html").is_file(), page


def test_every_doc_page_is_in_the_nav():
    """A page under docs/ that the nav does not list would be unreachable from the manual."""
    nav = (REPO / "mkdocs.yml").read_text()
    pages = sorted(p.name for p in (REPO / "docs").glob("*.md"))
    assert pages and all(page in nav for page in pages), [p for p in pages if p not in nav]


def test_readme_links_to_existing_pages():
    import re

    readme = (REPO / "README.md").read_text()
    links = re.findall(r"\]\((docs/[^)#]+)", readme)
    assert links and all((REPO / link).is_file() for link in links), links
