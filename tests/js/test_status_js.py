"""The page's session statuses (frontend/js/status.js) are the backend's SessionStatus, word for word."""

from __future__ import annotations

import re
from pathlib import Path

from pidlab.core.status import TERMINAL, SessionStatus

STATUS_JS = Path(__file__).resolve().parents[2] / "frontend" / "js" / "status.js"


def _js_block(name: str) -> str:
    text = STATUS_JS.read_text()
    match = re.search(rf"export const {name} = [^;]*;", text, re.S)
    assert match, f"{name} not found in {STATUS_JS}"
    return match.group(0)


def test_page_statuses_equal_the_backend_enum() -> None:
    pairs = dict(re.findall(r'^\s*([A-Z_]+): "([a-z_]+)",', _js_block("SessionStatus"), re.M))
    assert pairs == {s.name: s.value for s in SessionStatus}


def test_page_terminal_statuses_equal_the_backend_set() -> None:
    names = set(re.findall(r"SessionStatus\.([A-Z_]+)", _js_block("TERMINAL")))
    assert names == {s.name for s in TERMINAL}
