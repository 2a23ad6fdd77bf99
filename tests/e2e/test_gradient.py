"""The probe card's gradient choice in a real Chromium against a real ``pidlab serve``: the
horizon and impulse probes, the Markov-parameter plot, the learning card's gradient line, and
the session body the page sends for each."""

from __future__ import annotations

import re

import numpy as np
import pytest
from playwright.sync_api import Page, expect

from .conftest import Recorder

pytestmark = pytest.mark.e2e

TERMINAL = re.compile(r"^(converged|max_episodes|diverged|stopped)$")


def _session_body(page: Page, episodes: int) -> dict:
    page.get_by_label("Max episodes").fill(str(episodes))
    with page.expect_request(lambda r: r.url.endswith("/api/sessions") and r.method == "POST") as req:
        page.get_by_role("button", name="Start learning").click()
    expect(page.get_by_role("status")).to_have_text(TERMINAL, timeout=60_000)
    return req.value.post_data_json


def test_horizon_probe_and_session(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    note = page.locator("[data-gradient-note]")
    expect(note).to_contain_text("one-step")
    page.get_by_label("Gradient", exact=True).select_option("horizon")
    page.get_by_label("Horizon h").fill("3")
    expect(page.get_by_label("Markov parameters L")).to_be_hidden()
    page.get_by_role("button", name="Probe Jacobian").click()
    expect(page.locator("[data-probe-matrices] caption", has_text="horizon h per pair")).to_be_visible()
    expect(page.locator("[data-jhat-source]")).to_contain_text("horizon probe")
    expect(note).to_contain_text("h = 3")
    expect(page.locator("[data-rel-error]")).to_contain_text("%")
    body = _session_body(page, 2)
    assert body["horizon"] == [[3, 3], [3, 3]]
    assert isinstance(body["jacobian"], list)
    # "auto" on the catamaran (no dead time) is h = 1 everywhere: the paper's one-step law
    page.get_by_label("Horizon h").fill("auto")
    page.get_by_role("button", name="Probe Jacobian").click()
    expect(page.locator("[data-jhat-source]")).to_contain_text("from the probe")
    expect(note).to_contain_text("one-step")
    assert rec.console_errors == [] and rec.page_errors == []


def test_impulse_probe_plots_markov_parameters_and_drives_the_session(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    page.get_by_label("Gradient", exact=True).select_option("impulse")
    page.get_by_label("Markov parameters L").fill("20")
    page.get_by_role("button", name="Probe Jacobian").click()
    figure = page.locator('[data-plot="markov"]')
    expect(figure).to_be_visible()
    # one estimated and one model trace per output–input pair, 20 lags each
    page.wait_for_function(
        "() => { const el = document.querySelector('[data-plot=markov]');"
        " return el && el.data && el.data.length === 8 }")
    lengths = page.evaluate("() => document.querySelector('[data-plot=markov]').data.map(t => t.x.length)")
    assert lengths == [20] * 8
    est = np.array(page.evaluate("() => document.querySelector('[data-plot=markov]').data[0].y"))
    model = np.array(page.evaluate("() => document.querySelector('[data-plot=markov]').data[1].y"))
    # the plot shows the fit beside the model (its accuracy is tests/core/test_probe_impulse.py's:
    # here the catamaran's response outlasts L = 20, and the tail acts as noise on the fit)
    assert np.abs(est - model).max() < 0.3 * np.abs(model).max()
    expect(page.locator("[data-probe-matrices] caption", has_text="M̂_1")).to_be_visible()
    note = page.locator("[data-gradient-note]")
    expect(note).to_contain_text("impulse response M_1…M_20")
    page.get_by_label("η (learning rate)").fill("0.001")
    body = _session_body(page, 2)
    assert body["jacobian"] == "probe"
    assert body["gradient"]["type"] == "impulse"
    assert np.asarray(body["gradient"]["markov"]).shape == (20, 2, 2)
    # typing Ĵ by hand goes back to a Jacobian gradient
    cells = page.locator("[data-jhat-editor] input")
    cells.first.fill("0.0001")
    expect(note).to_contain_text("one-step")
    assert rec.console_errors == [] and rec.page_errors == []


def test_a_reopened_session_keeps_its_gradient(lab: tuple[Page, Recorder]) -> None:
    # A per-pair horizon session, started as this page's identity, then opened from History:
    # the learning card names its gradient, the results say it, the row lists it, and running
    # it again sends the same horizon (before, the reopened form fell back to one-step).
    page, rec = lab
    jac = [[8.3e-05, 6.3e-05], [-2.9e-04, 3.69e-04]]
    r = page.request.post("/api/sessions", data={"plant": "catamaran", "max_episodes": 2,
                                                 "jacobian": jac, "horizon": [[1, 2], [2, 1]]})
    assert r.status == 201, r.text()
    sid = r.json()["id"]
    for _ in range(600):
        if TERMINAL.match(page.request.get(f"/api/sessions/{sid}").json()["status"]):
            break
        page.wait_for_timeout(100)
    page.get_by_role("tab", name="History").click()
    row = page.locator(f'[data-history-list] tr[data-session-id="{sid}"]')
    expect(row.locator("[data-gradient]")).to_have_text(" · horizon h = 1…2")
    row.get_by_role("button", name="Open").click()
    expect(page.locator("[data-gradient-note]")).to_contain_text("h per pair 1…2")
    expect(page.locator('[data-words="gradient"]')).to_contain_text("horizon Jacobian Ĵ_h (h per pair 1…2)")
    body = _session_body(page, 2)
    assert body["horizon"] == [[1, 2], [2, 1]]
    assert body["jacobian"] == jac
    assert rec.console_errors == [] and rec.page_errors == []
