"""LICENSE, CITATION.cff and the README's BibTeX say the same as pyproject.toml and each other."""

import re
from pathlib import Path

import pytest
import yaml

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parents[1]


def _words(text: str) -> str:
    return " ".join(text.replace("{", "").replace("}", "").split())


def test_license_and_citation_match_the_package_metadata():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert project["license"] == {"text": "MIT"}
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")
    assert citation["cff-version"] == "1.2.0"
    assert citation["license"] == "MIT" and citation["version"] == project["version"]
    assert [a["name"] for a in citation["authors"]] == [a["name"] for a in project["authors"]]


def test_the_readme_cites_the_paper_by_the_title_in_citation_cff():
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    readme = (ROOT / "README.md").read_text()
    entry = re.search(r"@misc\{coopuq,(.*?)\n\}", readme, re.S).group(1)
    title = re.search(r"title\s*=\s*\{(.*?)\},\n", entry, re.S).group(1)
    assert _words(title) == _words(citation["preferred-citation"]["title"])
    paper = ROOT.parent / "shared" / "paper" / "coopuq_paper.txt"
    if paper.is_file():  # the title as the paper prints it
        assert _words(title) in paper.read_text()
