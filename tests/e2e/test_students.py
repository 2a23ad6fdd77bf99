"""What broke for students (issue 12, item 8), each in a real Chromium against a real ``pidlab serve``."""

from __future__ import annotations

import json
import re
import urllib.request
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from .conftest import ROOT, Recorder, new_page, open_lab, wait_ready
from .test_dashboard import EQ33, _episode_frames, _start, _wait_end

pytestmark = pytest.mark.e2e

FOCUSABLE_IN_PLOTS = """() => Array.from(document.querySelectorAll('[data-plot] *')).filter(el =>
  el.tabIndex >= 0 && !el.disabled && el.getClientRects().length > 0 &&
  (el.matches('a[href], button, input, select, textarea, [tabindex]'))).length"""


def _is_create(r: object) -> bool:
    request = getattr(r, "request", r)
    return bool(request.url.endswith("/api/sessions") and request.method == "POST")  # type: ignore[attr-defined]


def _get_json(url: str) -> object:
    with urllib.request.urlopen(url, timeout=10) as res:
        return json.loads(res.read())


def _luminance(rgb: tuple[float, float, float]) -> float:
    """WCAG 2 relative luminance of an sRGB colour (0..255 channels)."""
    lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in (x / 255 for x in rgb)]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]


def _rgb(css: str) -> tuple[float, float, float]:
    parts = [float(x) for x in re.findall(r"[\d.]+", css)]
    assert len(parts) == 3 or (len(parts) == 4 and parts[3] == 1.0), f"not an opaque colour: {css}"
    return parts[0], parts[1], parts[2]


def _contrast(fg: str, bg: str) -> float:
    a, b = _luminance(_rgb(fg)), _luminance(_rgb(bg))
    return (max(a, b) + 0.05) / (min(a, b) + 0.05)


def test_a_rejected_start_clears_the_previous_result(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    _start(page, episodes=2)
    _wait_end(page)
    expect(page.locator("[data-comparison] table")).to_be_visible()
    page.get_by_label("Duration [s]").fill("-5")
    with page.expect_response(_is_create) as resp:
        _start(page)
    assert resp.value.status == 422
    # Nothing of the earlier session is left to be read as this one's result.
    expect(page.locator("[data-comparison] table")).to_have_count(0)
    expect(page.locator("[data-final-gains] table")).to_have_count(0)
    expect(page.get_by_role("status")).to_have_text("")
    expect(page.locator("[data-episode-count]")).to_have_text("—")
    expect(page.locator('[data-plot="cost"]')).to_have_attribute("data-empty", re.compile("."))
    expect(page.locator("[data-exports]")).to_be_hidden()


def test_all_weights_zero_is_said_where_the_student_looks(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    for w in ("W_P", "W_I", "W_D"):
        for out in ("heave", "pitch"):
            page.get_by_label(f"{w} {out}").fill("0")
    page.evaluate("() => document.querySelector('.sidebar').scrollTo(0, 0)")
    with page.expect_response(_is_create) as resp:
        _start(page)
    assert resp.value.status == 422
    message = page.locator(".field-error", has_text="all weights are zero")
    expect(message).to_be_visible()
    expect(message).to_be_in_viewport()
    # The keyboard is at the weights, which are marked invalid.
    focused = page.evaluate("() => document.activeElement.dataset.loc || ''")
    assert focused.startswith("weights.")
    expect(page.get_by_label("W_P heave")).to_have_attribute("aria-invalid", "true")


def test_focus_moves_to_stop_and_back_to_start(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    page.get_by_label("Max episodes").fill("3")
    page.get_by_role("button", name="Start learning").focus()
    page.keyboard.press("Enter")
    # Start is disabled while running; focus is on Stop, not lost to the page.
    expect(page.get_by_role("button", name="Stop", exact=True)).to_be_focused()
    _wait_end(page)
    expect(page.get_by_role("button", name="Start learning")).to_be_focused()


def test_plot_toolbars_are_not_in_the_tab_order(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    _start(page, episodes=2)
    _wait_end(page)
    page.locator('[data-plot="cost"]').hover()
    assert page.locator("[data-plot] .modebar-btn").count() > 0
    assert page.evaluate(FOCUSABLE_IN_PLOTS) == 0
    # Tabbing from the cost plot's PNG button reaches the gains plot's PNG button next.
    page.get_by_role("button", name="Download episode cost plot as PNG").focus()
    page.keyboard.press("Tab")
    expect(page.get_by_role("button", name="Download gains plot as PNG")).to_be_focused()
    # No plot offers to send itself anywhere.
    offers = '[data-title*="Chart Studio"], [data-title*="cloud"], .modebar-btn--logo'
    assert page.locator(offers).count() == 0


def test_plots_have_text_summaries(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    _start(page, episodes=4)
    _wait_end(page)
    frames = _episode_frames(rec)
    costs = [f["cost"] for f in frames]
    best = min(range(len(costs)), key=costs.__getitem__)
    for label in ("Episode cost", "Gains", "Outputs", "Inputs"):
        plot = page.get_by_role("img", name=label, exact=True)
        described = plot.get_attribute("aria-describedby")
        assert described
        text = page.locator(f"#{described}").text_content() or ""
        assert len(text) > 30, (label, text)
    summary = page.locator("#" + (page.get_by_role("img", name="Episode cost", exact=True)
                                  .get_attribute("aria-describedby") or ""))
    expect(summary).to_contain_text(f"{len(frames)} episodes")
    expect(summary).to_contain_text(f"at episode {frames[best]['index']}")
    gains = page.get_by_role("img", name="Gains", exact=True).get_attribute("aria-describedby") or ""
    expect(page.locator(f"#{gains}")).to_contain_text("K_P[bow foil←heave]")


@pytest.mark.parametrize("scheme", ["light", "dark"])
def test_better_cells_have_enough_contrast(browser: object, server: object, scheme: str) -> None:
    ctx, page, _ = new_page(browser, server.url, color_scheme=scheme)  # type: ignore[attr-defined]
    open_lab(page, Recorder())
    _start(page, episodes=2)
    _wait_end(page)
    cells = page.locator("[data-comparison] td.better")
    assert cells.count() >= 1
    styles = page.evaluate("""() => Array.from(document.querySelectorAll('[data-comparison] td.better'))
      .map(td => { const cs = getComputedStyle(td); return [cs.color, cs.backgroundColor]; })""")
    for fg, bg in styles:
        assert _contrast(fg, bg) >= 4.5, (scheme, fg, bg, _contrast(fg, bg))
    ctx.close()  # type: ignore[attr-defined]


def test_the_page_has_one_heading_of_level_one(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    h1 = page.get_by_role("heading", level=1)
    expect(h1).to_have_count(1)
    expect(h1).to_be_visible()
    expect(h1).to_contain_text("pidlab")


def test_gain_lines_are_named_with_a_legend_and_pngs_have_titles(
    lab: tuple[Page, Recorder], server: object
) -> None:
    page, _ = lab
    plant = _get_json(f"{server.url}/api/plants/catamaran")  # type: ignore[attr-defined]
    assert isinstance(plant, dict)
    _start(page, episodes=2)
    _wait_end(page)
    names = page.evaluate("() => document.querySelector('[data-plot=gains]').data.map(t => t.name)")
    expected = [f"{kind}[{u['name']}←{y['name']}]" for kind in ("K_P", "K_I", "K_D")
                for u in plant["inputs"] for y in plant["outputs"]]
    assert names == expected
    assert page.evaluate("() => document.querySelector('[data-plot=gains]')._fullLayout.showlegend") is True
    expect(page.locator('[data-plot="gains"] .legend .traces')).to_have_count(12)
    # The PNG export draws a title and the legend (recorded at Plotly's door).
    page.evaluate("""() => { const orig = Plotly.toImage; window.__exported = [];
      Plotly.toImage = (fig, opts) => { window.__exported.push(fig.layout); return orig(fig, opts); }; }""")
    for key, button in (("gains", "Download gains plot as PNG"), ("outputs", "Download outputs plot as PNG")):
        with page.expect_download() as dl:
            page.get_by_role("button", name=button).click()
        assert dl.value.suggested_filename == f"pidlab-{key}.png"
        assert Path(dl.value.path()).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    exported = page.evaluate("() => window.__exported")
    assert exported[0]["title"]["text"].startswith("Gains")
    assert "Hydrofoil catamaran" in exported[0]["title"]["text"]
    assert exported[1]["title"]["text"].startswith("Outputs")
    assert all(layout["showlegend"] for layout in exported)


def test_the_jacobian_used_is_shown_when_the_server_probes(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    # Nothing typed into Ĵ: the server probes at Start.
    cells = page.locator("[data-jhat-editor] input")
    assert all(cells.nth(i).input_value() == "" for i in range(cells.count()))
    _start(page, episodes=2)
    _wait_end(page)
    used = page.locator("[data-jhat-used]")
    expect(used.locator("table")).to_be_visible()
    expect(used).to_contain_text("probed by the server")
    values = used.locator("td.num").evaluate_all("tds => tds.map(td => Number(td.title))")
    assert len(values) == 4
    for k, v in enumerate(values):
        assert v == pytest.approx(EQ33[k // 2][k % 2], rel=0.03)


def test_log_axis_ticks_read_cleanly(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    _start(page, episodes=12)
    _wait_end(page)
    costs = [f["cost"] for f in _episode_frames(rec)]
    labels = page.locator('[data-plot="cost"] .ytick text').all_text_contents()
    assert len(labels) >= 2
    powers = [t for t in labels if re.fullmatch(r"10[⁻⁰¹²³⁴⁵⁶⁷⁸⁹]*|1", t)]
    # Either every label is a power of ten, or none is (never "2, 10⁴, 5, 2").
    assert len(powers) in (0, len(labels)), labels
    values = page.evaluate("() => document.querySelector('[data-plot=cost]')._fullLayout.yaxis.tickvals")
    for v in values:
        assert min(costs) * (1 - 1e-9) <= v <= max(costs) * (1 + 1e-9)
    if not powers:
        assert all(re.fullmatch(r"\d+(\.\d+)?", t) for t in labels), labels


def test_a_decimal_comma_is_read_as_a_decimal_point(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    eta = page.get_by_label("η (learning rate)")
    eta.fill("0,5")
    page.get_by_label("Max episodes").fill("2")
    with page.expect_request(lambda r: r.url.endswith("/api/sessions") and r.method == "POST") as req:
        page.get_by_role("button", name="Start learning").click()
    assert json.loads(req.value.post_data or "{}")["eta"] == 0.5
    expect(eta).to_have_value("0.5")  # the field shows the number as it was read
    _wait_end(page)
    # Two decimal marks are refused at the field, before anything is sent.
    eta.fill("1,000.5")
    sent: list[str] = []
    page.on("request", lambda r: sent.append(r.url) if _is_create(r) else None)
    page.get_by_role("button", name="Start learning").click()
    expect(eta).to_have_attribute("aria-invalid", "true")
    expect(page.locator(".field", has=eta).locator(".field-error")).to_contain_text("decimal mark")
    assert sent == []


def test_a_reload_shows_the_last_session_again(lab: tuple[Page, Recorder]) -> None:
    page, _ = lab
    page.get_by_label("W_P heave").fill("120")
    _start(page, episodes=3)
    status = _wait_end(page)
    session_id = page.locator("[data-session-id]").get_attribute("title")
    page.reload()
    wait_ready(page)
    expect(page.get_by_role("status")).to_have_text(status)
    expect(page.locator("[data-session-id]")).to_have_attribute("title", session_id or "")
    expect(page.locator("[data-comparison] table")).to_be_visible()
    expect(page.get_by_label("W_P heave")).to_have_value("120")
    page.wait_for_function("() => document.querySelector('[data-plot=cost]').data?.[0]?.x.length === 3")


def test_a_queued_session_shows_its_place_in_line(browser: object, start_server: object) -> None:
    srv = start_server({"PIDLAB_MAX_RUNNING": "1"})  # type: ignore[operator]
    ctx1, busy, _ = new_page(browser, srv.url)
    open_lab(busy, Recorder())
    # A long quadruple-tank session holds the only worker (as in the Stop test).
    plant = busy.get_by_label("Plant", exact=True)
    plant.select_option(label=next(o for o in plant.locator("option").all_inner_texts()
                                   if o.lower().startswith("quadruple")))
    expect(busy.get_by_label("W_P h1")).to_be_visible()
    busy.get_by_label("Duration [s]").fill("10000")
    busy.get_by_label("η (learning rate)").fill("0.05")
    _start(busy, episodes=1000)
    expect(busy.get_by_role("status")).to_have_text("running", timeout=30_000)
    # A classmate starts a heavy session too, so it waits for the only place (a light one
    # would take the scheduler's express place at once, which test_lab_attacks checks).
    ctx2, page, _ = new_page(browser, srv.url)
    open_lab(page, Recorder())
    plant = page.get_by_label("Plant", exact=True)
    plant.select_option(label=next(o for o in plant.locator("option").all_inner_texts()
                                   if o.lower().startswith("quadruple")))
    expect(page.get_by_label("W_P h1")).to_be_visible()
    page.get_by_label("Duration [s]").fill("10000")
    _start(page, episodes=1000)
    expect(page.get_by_role("status")).to_have_text("queued")
    doc = page.evaluate("""async () => (await fetch('/api/sessions/' +
      document.querySelector('[data-session-id]').title)).json()""")
    assert doc["status"] == "queued"
    assert doc["queue_position"] == 1
    expect(page.locator("[data-queue]")).to_have_text("next in line")
    page.get_by_role("button", name="Stop", exact=True).click()  # stopped before it started
    expect(page.get_by_role("status")).to_have_text("stopped", timeout=60_000)
    expect(page.locator("[data-queue]")).to_have_text("")
    busy.get_by_role("button", name="Stop", exact=True).click()
    expect(busy.get_by_role("status")).to_have_text("stopped", timeout=60_000)
    ctx2.close()  # type: ignore[attr-defined]
    ctx1.close()  # type: ignore[attr-defined]


NO_OVERFLOW = """() => {
  const vw = document.documentElement.clientWidth;
  const out = [];
  for (const el of document.querySelectorAll('body *')) {
    const skip = '.table-wrap, .sr-only, .skip-link, [data-plot], .model-grid';
    if (!el.getClientRects().length || el.closest(skip)) continue;
    const r = el.getBoundingClientRect();
    if (r.width && r.right > vw + 0.5) out.push(el.tagName + '.' + el.className + ' ' + Math.round(r.right));
  }
  return {scroll: document.documentElement.scrollWidth, vw, out: out.slice(0, 10)};
}"""


@pytest.mark.parametrize("scheme", ["light", "dark"])
def test_nothing_overflows_at_390_px(browser: object, server: object, scheme: str, artifacts: Path) -> None:
    ctx, page, rec = new_page(browser, server.url, width=390, height=844, color_scheme=scheme)  # type: ignore[attr-defined]
    open_lab(page, rec)
    result = page.evaluate(NO_OVERFLOW)
    assert result["scroll"] <= 390 and result["out"] == [], result
    _start(page, episodes=2)
    _wait_end(page)
    result = page.evaluate(NO_OVERFLOW)
    assert result["scroll"] <= 390 and result["out"] == [], result
    page.evaluate("() => window.scrollTo(0, 0)")
    page.screenshot(path=str(artifacts / f"dashboard-390-{scheme}.png"), full_page=True)
    # History: each row's actions are on screen without scrolling the table.
    page.get_by_role("tab", name="History").click()
    row = page.locator("[data-history-list] tbody tr").first
    for name in ("Open", "JSON", "CSV", "Delete"):
        box = row.get_by_role("button" if name in ("Open", "Delete") else "link",
                              name=re.compile(f"^{name}")).bounding_box()
        assert box and box["x"] >= 0 and box["x"] + box["width"] <= 390, (name, box)
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 390
    page.screenshot(path=str(artifacts / f"history-390-{scheme}.png"))
    assert rec.console_errors == [] and rec.page_errors == []
    ctx.close()  # type: ignore[attr-defined]


def test_the_access_dialog_fits_at_390_px(browser: object, start_server: object, artifacts: Path) -> None:
    srv = start_server({"PIDLAB_ACCESS_CODE": "narrow-1"})  # type: ignore[operator]
    ctx, page, _ = new_page(browser, srv.url, width=390, height=700)
    page.goto("/")
    dialog = page.get_by_role("dialog", name="Access code")
    expect(dialog).to_be_visible()
    for el in (dialog, dialog.get_by_label("Access code"), dialog.get_by_role("button", name="Enter")):
        box = el.bounding_box()
        assert box and box["x"] >= 0 and box["x"] + box["width"] <= 390 and box["y"] >= 0 \
            and box["y"] + box["height"] <= 700, box
    page.screenshot(path=str(artifacts / "gate-390.png"))
    dialog.get_by_label("Access code").fill("narrow-1")
    dialog.get_by_role("button", name="Enter").click()
    wait_ready(page)
    ctx.close()  # type: ignore[attr-defined]


def test_plant_parameters_come_from_the_api(lab: tuple[Page, Recorder], server: object) -> None:
    page, _ = lab
    plants = _get_json(f"{server.url}/api/plants")  # type: ignore[attr-defined]
    assert isinstance(plants, list)
    with_params = [p for p in plants if p.get("parameters")]
    assert with_params, "no catalog plant publishes parameters"
    select = page.get_by_label("Plant", exact=True)
    for plant in with_params:
        select.select_option(plant["id"])
        for param in plant["parameters"]:
            group = page.get_by_role("group", name=param["label"])
            expect(group).to_be_visible()
            for choice in param["choices"]:
                radio = group.get_by_label(choice["label"])
                expect(radio).to_have_count(1)
                if choice["value"] == param["default"]:
                    expect(radio).to_be_checked()
            last = param["choices"][-1]
            with page.expect_request(lambda r: "/api/plants/describe" in r.url) as req:
                group.get_by_label(last["label"]).check()
            body = json.loads(req.value.post_data or "{}")
            assert body["plant"] == {"id": plant["id"], "params": {param["name"]: last["value"]}}
    # A plant without parameters shows none.
    select.select_option(next(p["id"] for p in plants if not p.get("parameters")))
    expect(page.locator("[data-plant-params] fieldset")).to_have_count(0)


def test_the_page_names_no_plant_and_has_no_inline_code() -> None:
    html = (ROOT / "frontend" / "index.html").read_text()
    assert not re.search(r"<script(?![^>]*\bsrc=)[^>]*>", html), "inline <script>"
    assert not re.search(r"\son[a-z]+\s*=", html), "inline event handler"
    assert not re.search(r"\sstyle\s*=", html), "inline style attribute"
    for path in [ROOT / "frontend" / "index.html", *sorted((ROOT / "frontend" / "js").rglob("*.js"))]:
        text = path.read_text()
        assert "quadruple" not in text.lower() and "catamaran" not in text.lower(), path
        assert "operating_point" not in text and "operating-point" not in text, path


@pytest.mark.parametrize("width", [1440, 1024, 390])
@pytest.mark.parametrize("scheme", ["light", "dark"])
def test_screenshots(browser: object, server: object, artifacts: Path, width: int, scheme: str) -> None:
    ctx, page, rec = new_page(browser, server.url, width=width, height=900, color_scheme=scheme)  # type: ignore[attr-defined]
    open_lab(page, rec)
    page.get_by_role("button", name="Probe Jacobian").click()
    expect(page.locator("[data-rel-error]")).to_contain_text("%")
    _start(page, episodes=6)
    _wait_end(page)
    page.evaluate("() => window.scrollTo(0, 0)")
    page.screenshot(path=str(artifacts / f"lab-{width}-{scheme}.png"), full_page=True)
    assert page.evaluate("() => document.documentElement.scrollWidth") <= width
    assert rec.console_errors == [] and rec.page_errors == []
    ctx.close()  # type: ignore[attr-defined]
