"""What the browser-check tests share: the Chromium skip and the check's JSON report."""

import json

import pytest

from experiments.browser.check import find_chromium

CHROMIUM = find_chromium()
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium binary (apt-get install chromium, or set $CHROMIUM)"
)


def report(out) -> dict:
    """browser_check.json of a check run with --out `out`."""
    return json.loads((out / "browser_check.json").read_text())
