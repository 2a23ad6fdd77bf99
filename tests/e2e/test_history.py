"""History a student can use: sessions told apart (name, W, η, Ĵ, status, best cost), renamed,
compared (every differing setting, both trajectories on one plot), deleted with a confirmation
and an Undo. A real server, a real Chromium; sessions created under the page's own identity."""

from __future__ import annotations

import re
import time
from typing import Any

import pytest
from playwright.sync_api import expect

from .conftest import new_page, open_lab

pytestmark = pytest.mark.e2e

J_EQ33 = [[0.000083, 0.000063], [-0.000290, 0.000369]]
TERMINAL = {"converged", "max_episodes", "stopped", "diverged", "failed"}


def _session(page: Any, **body: Any) -> dict[str, Any]:
    """Start a session as the page's identity (its cookies) and wait for its end."""
    r = page.request.post("/api/sessions", data={"plant": "catamaran", "max_episodes": 2, **body})
    assert r.status == 201, r.text()
    sid = r.json()["id"]
    end = time.monotonic() + 120
    while time.monotonic() < end:
        doc: dict[str, Any] = page.request.get(f"/api/sessions/{sid}").json()
        if doc["status"] in TERMINAL:
            return doc
        page.wait_for_timeout(100)
    raise AssertionError(f"session {sid} did not end")


def _gone(page: Any, sid: str, seconds: float = 30) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if page.request.get(f"/api/sessions/{sid}").status == 404:
            return True
        page.wait_for_timeout(200)
    return False


def _history(page: Any) -> Any:
    page.get_by_role("tab", name="History").click()
    rows = page.locator("[data-history-list] tbody tr:visible")
    expect(rows.first).to_be_visible()
    return rows


def test_rows_tell_sessions_apart_and_a_name_sticks(browser: Any, server: Any) -> None:
    ctx, page, rec = new_page(browser, server.url)
    open_lab(page, rec)
    probed = _session(page)
    given = _session(page, eta=0.5, jacobian=J_EQ33, weights={"W_P": [10, 500], "W_I": [0, 0],
                                                                "W_D": [10, 1]})
    rows = _history(page)
    expect(rows).to_have_count(2)
    a = rows.filter(has=page.locator(f'[data-compare-id="{probed["id"]}"]'))
    b = rows.filter(has=page.locator(f'[data-compare-id="{given["id"]}"]'))
    w = probed["request"]["weights"]
    expect(a).to_contain_text(f"P ({w['W_P'][0]:g}, {w['W_P'][1]:g})")
    expect(b).to_contain_text("P (10, 500) · I (0, 0) · D (10, 1)")
    expect(b.locator("td.num").first).to_have_text("0.5")
    expect(a.locator("[data-jhat-source]")).to_have_text("probed by the server · one-step")
    expect(b.locator("[data-jhat-source]")).to_contain_text("given")
    expect(a.locator(".badge")).to_have_text(probed["status"])
    best = min(e["cost"] for e in given["episodes"])
    shown = b.locator("td.num").last.inner_text()
    assert float(shown) == pytest.approx(best, rel=1e-3)
    expect(a.locator("[data-session-name]")).to_have_text("untitled")
    # rename inline; Escape cancels, Enter saves; the server keeps it
    a.get_by_role("button", name=re.compile("^Rename")).click()
    name = page.get_by_label("Session name")
    expect(name).to_be_focused()
    name.fill("nothing")
    name.press("Escape")
    expect(a.locator("[data-session-name]")).to_have_text("untitled")
    a.get_by_role("button", name=re.compile("^Rename")).click()
    page.get_by_label("Session name").fill("  η = 1, probed  ")
    page.get_by_label("Session name").press("Enter")
    expect(a.locator("[data-session-name]")).to_have_text("η = 1, probed")
    assert page.request.get(f"/api/sessions/{probed['id']}").json()["name"] == "η = 1, probed"
    # too long: the server's refusal, at the field, in the page's words
    a.get_by_role("button", name=re.compile("^Rename")).click()
    page.get_by_label("Session name").evaluate("el => { el.maxLength = 500; }")
    page.get_by_label("Session name").fill("x" * 81)
    page.get_by_label("Session name").press("Enter")
    expect(a.locator(".field-error")).to_have_text("Name may be at most 80 characters.")
    page.get_by_label("Session name").press("Escape")
    page.reload()
    open_lab(page, rec)
    rows = _history(page)
    expect(rows.filter(has_text="η = 1, probed")).to_have_count(1)
    assert rec.page_errors == []
    ctx.close()


def test_compare_shows_every_difference_and_both_trajectories(browser: Any, server: Any) -> None:
    ctx, page, rec = new_page(browser, server.url)
    open_lab(page, rec)
    a = _session(page)
    b = _session(page, eta=0.5, scenario={"disturbance": {"type": "wave", "amplitude": [4, 4],
                                                          "frequency": 0.8, "phase": [0, 1]}})
    rows = _history(page)
    expect(page.get_by_role("button", name=re.compile("^Compare selected"))).to_be_disabled()
    for doc in (a, b):
        page.locator(f'[data-compare-id="{doc["id"]}"]').check()
    page.get_by_role("button", name="Compare selected").click()
    panel = page.locator("[data-compare-panel]")
    expect(panel).to_be_visible()
    diffs = panel.locator("[data-diffs] tbody tr")
    # exactly the settings that differ: η and the wave amplitude (checked against the requests)
    expect(diffs).to_have_count(2)
    assert a["request"]["eta"] != b["request"]["eta"]
    eta_row = panel.locator('[data-diffs] tr[data-setting="eta"]')
    expect(eta_row.locator("th")).to_have_text("η (learning rate)")
    expect(eta_row.locator("td").nth(1)).to_have_text("0.5")
    amp = panel.locator('[data-diffs] tr[data-setting="scenario.disturbance.amplitude"]')
    expect(amp.locator("th")).to_have_text("Amplitude")
    expect(amp.locator("td").nth(0)).to_have_text("(5, 5)")
    expect(amp.locator("td").nth(1)).to_have_text("(4, 4)")
    # outputs and inputs of both sessions on one plot each: 2 sessions × 2 channels traces
    for key in ("compare-outputs", "compare-inputs"):
        plot = page.locator(f'[data-plot="{key}"]')
        expect(plot.locator(".main-svg").first).to_be_attached()
        names = plot.evaluate("el => (el.data || []).map(d => d.name)")
        assert len(names) == 4 and len(set(names)) == 2, names
    expect(page.locator('[data-summary="compare-outputs"]')).to_contain_text("From t =")
    # deleting one of the compared sessions takes it out of the comparison
    row = rows.filter(has=page.locator(f'[data-compare-id="{b["id"]}"]'))
    row.get_by_role("button", name=re.compile("^Delete")).click()
    row.get_by_role("button", name=re.compile("^Yes, delete")).click()
    expect(panel).to_be_hidden()
    expect(page.locator(".toast")).to_contain_text("left the comparison")
    page.locator(".toast").get_by_role("button", name="Undo").click()
    expect(row).to_be_visible()
    assert page.request.get(f"/api/sessions/{b['id']}").status == 200
    assert rec.page_errors == []
    ctx.close()


def test_delete_asks_first_and_undo_brings_it_back(browser: Any, server: Any) -> None:
    ctx, page, rec = new_page(browser, server.url)
    open_lab(page, rec)
    keep, drop, leave = _session(page), _session(page), _session(page)
    rows = _history(page)
    expect(rows).to_have_count(3)

    def row_of(doc: dict[str, Any]) -> Any:
        return page.locator(f'[data-history-list] tr[data-session-id="{doc["id"]}"]')

    # the first click only asks; Keep keeps it
    row_of(keep).get_by_role("button", name=re.compile("^Delete")).click()
    expect(row_of(keep)).to_contain_text("Delete this session?")
    row_of(keep).get_by_role("button", name="Keep").click()
    expect(row_of(keep).get_by_role("button", name=re.compile("^Delete"))).to_be_visible()
    # delete, then undo: the row is back and the server never lost it
    row_of(keep).get_by_role("button", name=re.compile("^Delete")).click()
    row_of(keep).get_by_role("button", name=re.compile("^Yes, delete")).click()
    expect(row_of(keep)).to_be_hidden()
    toast = page.locator(".toast")
    expect(toast).to_contain_text("Deleted")
    toast.get_by_role("button", name="Undo").click()
    expect(row_of(keep)).to_be_visible()
    # delete without undo: gone on the server once the toast has expired
    row_of(drop).get_by_role("button", name=re.compile("^Delete")).click()
    row_of(drop).get_by_role("button", name=re.compile("^Yes, delete")).click()
    assert page.request.get(f"/api/sessions/{drop['id']}").status == 200  # not yet
    expect(page.locator(".toast")).to_have_count(0, timeout=20_000)
    assert _gone(page, drop["id"])
    # leaving the page sends a waiting delete at once
    row_of(leave).get_by_role("button", name=re.compile("^Delete")).click()
    row_of(leave).get_by_role("button", name=re.compile("^Yes, delete")).click()
    page.goto("about:blank")
    end = time.monotonic() + 30
    while ctx.request.get(f"{server.url}/api/sessions/{leave['id']}").status != 404:
        assert time.monotonic() < end, "the delete waiting for its Undo was not sent on leaving"
        time.sleep(0.2)
    assert ctx.request.get(f"{server.url}/api/sessions/{keep['id']}").status == 200
    assert rec.page_errors == []
    ctx.close()
