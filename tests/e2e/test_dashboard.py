"""The dashboard in a real Chromium against a real ``pidlab serve``: probe, learn, stop, errors, history."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from .conftest import Recorder, new_page, wait_ready

pytestmark = pytest.mark.e2e

ENDED = re.compile(r"^(converged|max_episodes)$")
EQ33 = [[0.000083, 0.000063], [-0.000290, 0.000369]]


def _episode_frames(rec: Recorder) -> list[dict]:
    frames = [json.loads(f) for f in rec.ws_frames]
    return [f for f in frames if f.get("type") == "episode"]


def _start(page: Page, episodes: int | None = None) -> None:
    if episodes is not None:
        page.get_by_label("Max episodes").fill(str(episodes))
    page.get_by_role("button", name="Start learning").click()


def _wait_end(page: Page, pattern: re.Pattern[str] = ENDED, timeout: float = 60_000) -> str:
    status = page.get_by_role("status")
    expect(status).to_have_text(pattern, timeout=timeout)
    expect(page.locator("[data-comparison] table")).to_be_visible(timeout=timeout)
    # Plots redraw in batches: wait for the one after the end.
    page.wait_for_function(
        "() => { const el = document.querySelector('[data-plot=cost]');"
        " return el.data && el.data[0] && el.data[0].x.length ==="
        " Number(document.querySelector('[data-episode-count]').textContent.split(' ')[0]) }")
    return status.inner_text()


def test_page_loads_clean_and_local(browser: object, server: object) -> None:
    ctx, page, rec = new_page(browser, server.url)  # type: ignore[attr-defined]
    page.goto("/")
    wait_ready(page)
    # Defaults of the catamaran are filled in: paper-wave and the eq. 39 weights.
    expect(page.get_by_label("Duration [s]")).to_have_value("15")
    expect(page.get_by_label("Control start [s]")).to_have_value("5")
    expect(page.get_by_label("Disturbance")).to_have_value("wave")
    expect(page.get_by_label("W_P pitch")).to_have_value("5000")
    expect(page.get_by_label("W_D heave")).to_have_value("100")
    expect(page.get_by_label("η (learning rate)")).to_have_value("1")
    expect(page.get_by_label("Max episodes")).to_have_value("52")
    for name in ("Probe Jacobian", "Start learning", "Stop"):
        expect(page.get_by_role("button", name=name, exact=True)).to_be_visible()
    for label in ("Episode cost", "Outputs", "Inputs", "Gains"):
        expect(page.get_by_role("img", name=label, exact=True)).to_be_visible()
    expect(page.get_by_role("status")).to_have_count(1)
    # The convergence indicator answers for the default η.
    expect(page.locator("[data-conv-verdict]")).to_contain_text("converges")
    page.wait_for_load_state("networkidle")
    assert rec.console_errors == [] and rec.page_errors == []
    assert rec.foreign_requests() == []
    # Plotly is the pinned partial bundle, its version in the file name.
    assert any(re.search(r"/vendor/plotly-cartesian-\d+\.\d+\.\d+\.min\.js$", u) for u in rec.request_urls)
    ctx.close()


def test_probe_fills_the_jacobian(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    page.get_by_role("button", name="Probe Jacobian").click()
    expect(page.locator("[data-rel-error]")).to_contain_text("%")
    cells = page.locator("[data-jhat-editor] input")
    expect(cells).to_have_count(4)
    values = [[float(cells.nth(2 * i + j).input_value()) for j in range(2)] for i in range(2)]
    for i in range(2):
        for j in range(2):
            assert values[i][j] == pytest.approx(EQ33[i][j], rel=0.03)
    # Ĵ beside the exact J, and the probe's pulses plotted.
    expect(page.locator("[data-probe-matrices] table")).to_have_count(2)
    assert page.locator('[data-plot="probe"] .scatterlayer .trace').count() >= 4
    expect(page.locator("[data-jhat-source]")).to_contain_text("probe")
    # "Use eq. 33" types the paper's matrix into the same editor.
    page.get_by_role("button", name="Use eq. 33").click()
    expect(cells.nth(2)).to_have_value("-0.00029")
    # Pasting a whole matrix into the first cell fills the grid.
    page.get_by_role("button", name="Clear (server probes)").click()
    cells.first.focus()
    page.evaluate("""() => {
      const dt = new DataTransfer(); dt.setData('text/plain', '1 2; 3 4');
      document.activeElement.dispatchEvent(
        new ClipboardEvent('paste', {clipboardData: dt, bubbles: true, cancelable: true}));
    }""")
    expect(cells.nth(3)).to_have_value("4")
    assert rec.console_errors == []


def test_learning_streams_episodes_and_ends_with_comparison(
    lab: tuple[Page, Recorder], artifacts: object
) -> None:
    page, rec = lab
    page.get_by_role("button", name="Probe Jacobian").click()
    expect(page.locator("[data-rel-error]")).to_contain_text("%")
    _start(page)
    status = _wait_end(page)
    frames = _episode_frames(rec)
    assert len(frames) >= 2 and frames[-1]["index"] == len(frames)
    assert any(json.loads(f).get("type") == "end" for f in rec.ws_frames)
    expect(page.locator("[data-episode-count]")).to_contain_text(str(len(frames)))
    # The plots hold the session: one cost point per episode, one gain trace per entry.
    n_points = page.evaluate(
        "() => document.querySelector('[data-plot=cost]').data[0].x.length")
    assert n_points == len(frames)
    assert page.evaluate("() => document.querySelector('[data-plot=gains]').data.length") == 12
    assert page.evaluate("() => document.querySelector('[data-plot=cost]').layout.yaxis.type") == "log"
    # Outputs and inputs: the episode (or best gains) and the dashed LQR baseline.
    dashes = page.evaluate(
        "() => document.querySelector('[data-plot=outputs]').data.map(t => t.line.dash)")
    assert "dash" in dashes and "solid" in dashes
    # Redraws are batched: never two within 200 ms.
    times = page.evaluate("() => window.pidlab.drawTimes.slice()")
    gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
    assert all(g >= 200 for g in gaps), gaps
    # The comparison table marks the better value of every row, and the gains are shown.
    table = page.locator("[data-comparison] table")
    expect(table.locator("th", has_text="IAE").first).to_be_visible()
    assert table.locator("td.better").count() >= 6
    expect(page.locator("[data-final-gains] table")).to_have_count(3)
    assert page.locator("[data-reason]").inner_text().strip() not in ("", "—")
    assert status in ("converged", "max_episodes")
    page.evaluate("() => window.scrollTo(0, 0)")
    page.screenshot(path=str(artifacts / "dashboard-finished-session.png"), full_page=True)  # type: ignore[operator]
    assert rec.console_errors == [] and rec.page_errors == []
    assert rec.foreign_requests() == []


def test_stop_ends_a_running_session(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    # A long session with a small η so that it neither diverges nor settles early: the
    # quadruple tank (RK4 between samples) with 10000 s episodes, 1000 of them, is about ten
    # seconds of work here, so there is time to press Stop. (Catamaran sessions are over
    # within a second or two of being started.)
    plant = page.get_by_label("Plant", exact=True)
    options = plant.locator("option").all_inner_texts()
    plant.select_option(label=next(o for o in options if o.lower().startswith("quadruple")))
    expect(page.get_by_label("W_P h1")).to_be_visible()
    page.get_by_label("Duration [s]").fill("10000")
    page.get_by_label("η (learning rate)").fill("0.05")
    _start(page, episodes=1000)
    expect(page.locator("[data-episode-count]")).not_to_have_text("—", timeout=30_000)
    stop = page.get_by_role("button", name="Stop", exact=True)
    expect(stop).to_be_enabled()
    stop.click()
    status = _wait_end(page, re.compile(r"^stopped$"))
    assert status == "stopped"
    assert len(_episode_frames(rec)) < 1000
    expect(page.get_by_role("button", name="Start learning")).to_be_enabled()
    assert rec.console_errors == []


def test_bad_value_shows_a_message_at_its_field(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    duration = page.get_by_label("Duration [s]")
    duration.fill("-5")
    def is_create(r):  # type: ignore[no-untyped-def]
        return r.url.endswith("/api/sessions") and r.request.method == "POST"

    with page.expect_response(is_create) as resp:
        _start(page)
    assert resp.value.status == 422
    expect(duration).to_have_attribute("aria-invalid", "true")
    described = duration.get_attribute("aria-describedby") or ""
    message = page.locator(f"#{described.split()[-1]}")
    expect(message).to_be_visible()
    assert len(message.inner_text()) > 10
    # The message sits in the duration field's own box, not in a banner.
    assert page.locator(".field", has=duration).locator(".field-error").count() == 1
    # Fixing the value and starting again clears it.
    duration.fill("15")
    _start(page, episodes=3)
    expect(duration).not_to_have_attribute("aria-invalid", "true")
    _wait_end(page)


def test_a_client_side_problem_is_shown_at_its_field(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    cell = page.locator("[data-jhat-editor] input").first
    cell.fill("abc")
    _start(page)
    expect(cell).to_have_attribute("aria-invalid", "true")
    expect(page.locator(".field-error", has_text="number").first).to_be_visible()
    expect(page.get_by_role("status")).to_have_text("")


def test_a_saved_session_reopens(browser: object, server: object) -> None:
    ctx, page, rec = new_page(browser, server.url)  # type: ignore[attr-defined]
    page.goto("/")
    wait_ready(page)
    page.get_by_label("W_P heave").fill("150")
    _start(page, episodes=4)
    status = _wait_end(page)
    # A new page in the same browser identity: the session is in the history.
    page2 = ctx.new_page()  # type: ignore[attr-defined]
    page2.goto("/")
    wait_ready(page2)
    page2.get_by_role("tab", name="History").click()
    rows = page2.locator("[data-history-list] tbody tr")
    expect(rows).to_have_count(1)
    rows.first.get_by_role("button", name="Open").click()
    expect(page2.get_by_role("tab", name="Lab")).to_have_attribute("aria-selected", "true")
    expect(page2.get_by_role("status")).to_have_text(status)
    expect(page2.locator("[data-comparison] table")).to_be_visible()
    expect(page2.get_by_label("W_P heave")).to_have_value("150")
    expect(page2.get_by_label("Max episodes")).to_have_value("4")
    page2.wait_for_function("() => document.querySelector('[data-plot=cost]').data?.[0]?.x.length === 4")
    # Reopening again does not pile up plots or leave a socket open.
    for _ in range(3):
        page2.get_by_role("tab", name="History").click()
        page2.locator("[data-history-list] tbody tr").first.get_by_role("button", name="Open").click()
        expect(page2.get_by_role("status")).to_have_text(status)
    assert page2.evaluate("() => window.pidlab.livePlots()") <= 5
    assert page2.evaluate("() => window.pidlab.streamOpen()") is False
    ctx.close()  # type: ignore[attr-defined]


def test_history_compares_exports_and_deletes(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    _start(page, episodes=3)
    _wait_end(page)
    page.get_by_label("η (learning rate)").fill("2")
    _start(page, episodes=5)
    _wait_end(page)
    page.get_by_role("tab", name="History").click()
    rows = page.locator("[data-history-list] tbody tr")
    expect(rows).to_have_count(2)
    compare = page.locator("[data-compare]")
    expect(compare).to_be_disabled()
    for i in range(2):
        rows.nth(i).get_by_role("checkbox").check()
    compare.click()
    expect(page.get_by_role("img", name="Cost comparison")).to_be_visible()
    lengths = page.evaluate(
        "() => document.querySelector('[data-plot=compare]').data.map(t => t.x.length)")
    assert sorted(lengths) == [3, 5]
    expect(page.locator("[data-compare-body] article")).to_have_count(2)
    # Exports are plain downloads from the API.
    with page.expect_download() as dl:
        rows.first.get_by_role("link", name="JSON").click()
    doc = json.loads(Path(dl.value.path()).read_text())
    assert doc["status"] in ("converged", "max_episodes")
    with page.expect_download() as dl:
        rows.first.get_by_role("link", name="CSV").click()
    assert "," in Path(dl.value.path()).read_text().splitlines()[0]
    # A plot downloads as PNG.
    with page.expect_download() as dl:
        page.get_by_role("button", name="Download cost comparison plot as PNG").click()
    assert dl.value.suggested_filename.endswith(".png")
    page.get_by_role("button", name="Close comparison").click()
    rows.first.get_by_role("button", name=re.compile("^Delete")).click()
    rows.first.get_by_role("button", name=re.compile("^Yes, delete")).click()  # it asks first
    expect(page.locator("[data-history-list] tbody tr:visible")).to_have_count(1)


def test_theme_toggle_is_remembered(browser: object, server: object, artifacts: object) -> None:
    ctx, page, _ = new_page(browser, server.url, color_scheme="dark")  # type: ignore[attr-defined]
    page.goto("/")
    wait_ready(page)
    html = page.locator("html")
    expect(html).to_have_attribute("data-theme", "dark")  # prefers-color-scheme default
    switch = page.get_by_role("switch", name="Dark theme")
    expect(switch).to_have_attribute("aria-checked", "true")
    _start(page, episodes=2)
    _wait_end(page)
    bg = "() => document.querySelector('[data-plot=cost]')._fullLayout.paper_bgcolor"
    dark_bg = page.evaluate(bg)
    page.screenshot(path=str(artifacts / "dashboard-dark.png"))  # type: ignore[operator]
    switch.click()
    expect(html).to_have_attribute("data-theme", "light")
    expect(switch).to_have_attribute("aria-checked", "false")
    # The plots follow the theme.
    assert page.evaluate(bg) != dark_bg
    assert page.evaluate(bg) in ("#ffffff", "rgb(255, 255, 255)", "#fff")
    page.reload()
    wait_ready(page)
    expect(html).to_have_attribute("data-theme", "light")
    ctx.close()  # type: ignore[attr-defined]


def test_usable_at_1024_and_keyboard(browser: object, server: object, artifacts: object) -> None:
    ctx, page, rec = new_page(browser, server.url, width=1024, height=768)  # type: ignore[attr-defined]
    page.goto("/")
    wait_ready(page)
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 1024
    # Tabs move with the arrow keys.
    page.get_by_role("tab", name="Lab").focus()
    page.keyboard.press("ArrowRight")
    expect(page.get_by_role("tab", name="History")).to_be_focused()
    expect(page.get_by_role("tab", name="History")).to_have_attribute("aria-selected", "true")
    page.keyboard.press("ArrowLeft")
    # Enter in a learning field starts learning.
    eta = page.get_by_label("η (learning rate)")
    eta.focus()
    page.get_by_label("Max episodes").fill("2")
    eta.press("Enter")
    _wait_end(page)
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 1024
    page.screenshot(path=str(artifacts / "dashboard-1024.png"))  # type: ignore[operator]
    assert rec.console_errors == []
    ctx.close()  # type: ignore[attr-defined]


def test_other_plants(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    plant = page.get_by_label("Plant", exact=True)
    options = plant.locator("option").all_inner_texts()
    qt = next(o for o in options if o.lower().startswith("quadruple"))
    plant.select_option(label=qt)
    page.get_by_label("P+ (non-minimum phase)").check()
    expect(page.locator("[data-plant-info]")).to_contain_text("pump 1")
    expect(page.get_by_label("W_P h1")).to_be_visible()
    expect(page.get_by_role("button", name="Use eq. 33")).to_be_hidden()
    # A custom state-space model pasted as matrices.
    plant.select_option(label="Custom state-space model…")
    page.get_by_label("A (n×n)").fill("0 1; -2 -3")
    page.get_by_label("B (n×p)").fill("0; 1")
    page.get_by_label("C (q×n)").fill("1 0")
    page.get_by_label("Input names (comma separated, optional)").fill("force")
    page.get_by_label("Output names (comma separated, optional)").fill("position")
    page.get_by_role("button", name="Use this model").click()
    expect(page.get_by_label("W_P position")).to_be_visible()
    expect(page.locator(".exact-j table")).to_be_visible()
    # A malformed matrix is reported at its field.
    page.get_by_label("B (n×p)").fill("0; x")
    page.get_by_role("button", name="Use this model").click()
    expect(page.get_by_label("B (n×p)")).to_have_attribute("aria-invalid", "true")
    assert rec.console_errors == []
