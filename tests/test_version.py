"""The version is written once (chaints/_version.py); what must repeat it is checked here."""

from __future__ import annotations

import re
from importlib.metadata import version
from pathlib import Path

import chaints

ROOT = Path(__file__).resolve().parents[1]


def test_the_installed_package_the_citation_and_the_changelog_name_the_same_version():
    assert re.fullmatch(r"\d+\.\d+\.\d+", chaints.__version__)
    assert version("chaints") == chaints.__version__  # pyproject.toml reads _version.py
    cff = (ROOT / "CITATION.cff").read_text()
    assert re.search(rf"^version: {re.escape(chaints.__version__)}$", cff, re.M)
    changelog = (ROOT / "CHANGELOG.md").read_text()
    released = re.findall(r"^## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})$", changelog, re.M)
    assert released and released[0][0] == chaints.__version__  # the newest section
    date = re.search(r'^date-released: "(.+)"$', cff, re.M)
    assert date and date.group(1) == released[0][1]
