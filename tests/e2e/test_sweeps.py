"""The Sweep and Robustness panels in a real Chromium against a real ``pidlab serve`` whose
grid jobs run on its embedded Dask cluster: the heat map fills in, diverged points are drawn
as their own layer, a cell opens as a session (by mouse, or by keyboard from the grid of
points), cancel stops, a finished session's learned gains are compared with its baseline in
one click, and a reload shows the last sweep and study again."""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from typing import Any

import pytest
from playwright.sync_api import Page, expect

from .conftest import Recorder, Server, new_page, open_lab, wait_ready

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def grid_server(start_server: Any) -> Server:
    """A server whose embedded cluster has one worker process (the machine is shared)."""
    return start_server({"PIDLAB_DASK_WORKERS": "1"})


@pytest.fixture
def page(browser: object, grid_server: Server) -> Iterator[tuple[Page, Recorder]]:
    ctx, pg, rec = new_page(browser, grid_server.url)
    open_lab(pg, rec)
    yield pg, rec
    ctx.close()  # type: ignore[attr-defined]


def _axis(page: Page, k: int, path: str, scale: str, lo: float, hi: float, n: int) -> None:
    page.locator(f"[data-sweep-path='{k}']").select_option(path)
    page.locator(f"[data-sweep-scale='{k}']").select_option(scale)
    page.locator(f"#sw-{k}-lo").fill(str(lo))
    page.locator(f"#sw-{k}-hi").fill(str(hi))
    page.locator(f"#sw-{k}-n").fill(str(n))


def _cell_center(page: Page, ix: int, iy: int, nx: int, ny: int) -> tuple[float, float]:
    """Where cell (ix, iy) is on screen: the axes span [-0.5, n - 0.5], y upwards."""
    page.locator("[data-plot=sweep]").scroll_into_view_if_needed()
    box = page.locator("[data-plot=sweep] .nsewdrag").first.bounding_box()
    assert box is not None
    return (box["x"] + box["width"] * (ix + 0.5) / nx,
            box["y"] + box["height"] * (1 - (iy + 0.5) / ny))


def _session_after(page: Page, before: str | None) -> dict[str, Any]:
    """Wait for the Lab's session to be another one than ``before`` and to have ended."""
    page.wait_for_function(
        "(old) => { const s = window.pidlab.store.get('session'); return s && s.id !== old &&"
        " ['converged', 'max_episodes', 'diverged', 'stopped', 'failed'].includes(s.status)"
        " && s.best_cost !== null && s.best_cost !== undefined }", arg=before, timeout=60_000)
    return dict(page.evaluate("() => window.pidlab.store.get('session')"))


def _tab_to_grid(page: Page) -> dict[str, Any]:
    """From the metric select, Tab (the keyboard only) until a cell of the grid of points has
    focus; that cell's coordinates and name."""
    page.locator("[data-sweep-metric]").focus()
    for _ in range(8):
        page.keyboard.press("Tab")
        cell = _focused_cell(page)
        if cell is not None:
            return cell
    raise AssertionError("Tab never reached the grid of points")


def _focused_cell(page: Page) -> dict[str, Any] | None:
    return page.evaluate(  # type: ignore[no-any-return]
        "() => { const td = document.activeElement;"
        " if (!td || !td.closest('[data-sweep-grid]') || td.getAttribute('role') !== 'gridcell')"
        " return null; return {ix: +td.dataset.ix, iy: +td.dataset.iy,"
        " label: td.textContent, tabindex: td.tabIndex} }")


def _heat(page: Page) -> dict[str, Any]:
    return page.evaluate(  # type: ignore[no-any-return]
        "() => { const el = document.querySelector('[data-plot=sweep]');"
        " return {z: el.data[0].z, shapes: (el.layout.shapes || []).map(s =>"
        " [s.x0, s.x1, s.y0, s.y1])} }")


def test_keyboard_opens_a_sweep_point_as_a_click_does_and_a_reload_keeps_the_sweep(
        page: tuple[Page, Recorder], artifacts: Any) -> None:
    pg, rec = page
    pg.get_by_label("Max episodes").fill("4")
    _axis(pg, 0, "eta", "log", 0.5, 2, 2)
    _axis(pg, 1, "weights.W_P.1", "log", 1000, 20000, 2)
    x_label = pg.locator("[data-sweep-path='0'] option:checked").inner_text()
    y_label = pg.locator("[data-sweep-path='1'] option:checked").inner_text()
    pg.get_by_role("button", name="Run sweep").click()
    expect(pg.locator("[data-sweep-form]")).to_have_attribute("data-sweep-done", "finished",
                                                              timeout=120_000)
    state = pg.evaluate("() => window.pidlab.sweepState()")
    doc = pg.request.get(f"/api/sweeps/{state['id']}").json()
    xs, ys = doc["axes"][0]["values"], doc["axes"][1]["values"]
    assert xs == [0.5, 2] and ys == [1000, 20000]
    rows = {r["index"]: r for r in doc["rows"]}
    assert len(rows) == 4
    pg.wait_for_function("() => { const el = document.querySelector('[data-plot=sweep]');"
                         " return el.data && el.data[0].z.flat().filter(v => v !== null)"
                         ".length === 4 }")
    heat = _heat(pg)
    assert heat["shapes"] == []  # no outline while the grid is not in use

    # Tab reaches the grid; its one tabbable cell is the top-left one, named by its coordinates.
    cell = _tab_to_grid(pg)
    assert (cell["ix"], cell["iy"], cell["tabindex"]) == (0, 1, 0)
    assert cell["label"].startswith(f"{x_label} = 0.5, {y_label} = 20000: Best episode cost ")
    assert cell["label"].endswith(f"({rows[1]['status']})")  # index ix·ny + iy = 1
    # ... which is its accessible name, as Chromium computes it for a screen reader.
    expect(pg.get_by_role("grid", name="Sweep points").get_by_role(
        "gridcell", name=cell["label"], exact=True)).to_be_focused()
    assert pg.locator("[data-sweep-grid] [tabindex='0']").count() == 1
    pg.keyboard.press("ArrowRight")
    pg.keyboard.press("ArrowDown")
    pg.keyboard.press("ArrowDown")  # the bottom row already: stays
    cell = _focused_cell(pg)
    assert cell is not None and (cell["ix"], cell["iy"]) == (1, 0)
    assert cell["label"].startswith(f"{x_label} = 2, {y_label} = 1000: ")
    assert pg.locator("[data-sweep-grid] [tabindex='0']").count() == 1
    # The heat map outlines that cell, and the line under it names it.
    pg.wait_for_function("() => (document.querySelector('[data-plot=sweep]').layout.shapes"
                         " || []).length === 2")
    assert _heat(pg)["shapes"] == [pytest.approx([0.54, 1.46, -0.46, 0.46])] * 2  # inside (1, 0)
    expect(pg.locator("[data-sweep-cursor]")).to_have_text(f"{cell['label']}. Enter opens it in the Lab.")
    pg.locator("[data-sweep-panel]").screenshot(path=str(artifacts / "sweep-keyboard.png"))
    pg.keyboard.press("Enter")
    by_key = _session_after(pg, None)
    assert by_key["request"]["eta"] == xs[1]
    assert by_key["request"]["weights"]["W_P"][1] == ys[0]
    assert by_key["best_cost"] == rows[2]["best_cost"]  # ix 1, iy 0: the sweep's own session
    expect(pg.locator("[data-sweep-status]")).to_have_text(
        f"Opened {x_label} = 2, {y_label} = 1000 in the Lab.")
    # A click on that cell opens the same session.
    x, y = _cell_center(pg, 1, 0, 2, 2)
    pg.mouse.click(x, y)
    by_click = _session_after(pg, by_key["id"])
    assert by_click["request"] == by_key["request"]
    assert by_click["best_cost"] == by_key["best_cost"]
    assert rec.page_errors == [] and rec.console_errors == []

    # A reload shows the same sweep again (from the server's document), and its grid works.
    pg.reload()
    wait_ready(pg)
    expect(pg.locator("[data-sweep-form]")).to_have_attribute("data-sweep-done", "finished")
    again = pg.evaluate("() => window.pidlab.sweepState()")
    assert again == {**state, "done": 4}
    pg.wait_for_function("() => { const el = document.querySelector('[data-plot=sweep]');"
                         " return el.data && el.data[0].z.flat().filter(v => v !== null)"
                         ".length === 4 }")
    assert _heat(pg) == heat
    expect(pg.locator("[data-sweep-status]")).to_have_text("finished: 4 / 4 points")
    # The restored heat map (drawn once Plotly arrived, after the page was ready) takes clicks
    # before anything else redrew it.
    x, y = _cell_center(pg, 1, 1, 2, 2)
    pg.mouse.click(x, y)
    clicked = _session_after(pg, by_click["id"])  # the reload reopened by_click
    assert clicked["request"]["eta"] == xs[1]
    assert clicked["request"]["weights"]["W_P"][1] == ys[1]
    cell = _tab_to_grid(pg)
    assert (cell["ix"], cell["iy"]) == (1, 1)  # the click moved the grid's cursor there
    pg.keyboard.press("ArrowDown")
    pg.keyboard.press(" ")  # Space opens it too
    by_space = _session_after(pg, clicked["id"])
    assert by_space["request"]["eta"] == xs[1]
    assert by_space["request"]["weights"]["W_P"][1] == ys[0]
    assert rec.page_errors == [] and rec.console_errors == []


def test_cells_still_open_after_a_plant_change(page: tuple[Page, Recorder]) -> None:
    """Another plant empties the heat map (Plotly purges the element and its event hooks);
    back on the first plant, a new sweep's cells open again (on main they did not)."""
    pg, rec = page

    def run_sweep() -> None:
        pg.get_by_label("Max episodes").fill("2")
        _axis(pg, 0, "eta", "lin", 0.5, 1, 2)
        _axis(pg, 1, "weights.W_P.1", "lin", 1000, 2000, 1)
        pg.get_by_role("button", name="Run sweep").click()
        pg.wait_for_function("() => document.querySelector('[data-sweep-form]').dataset.sweepDone"
                             " === 'finished' && window.pidlab.sweepState()?.done === 2",
                             timeout=120_000)

    run_sweep()
    pg.locator("#plant-select").select_option("quadruple-tank")
    pg.wait_for_function("() => window.pidlab.sweepState() === null")
    pg.locator("#plant-select").select_option("catamaran")
    pg.wait_for_function("() => window.pidlab.store.get('plantSpec') === 'catamaran'"
                         " && window.pidlab.store.get('plant').outputs.length === 2")
    run_sweep()
    pg.wait_for_function("() => document.querySelector('[data-plot=sweep]').data?.[0].z.flat()"
                         ".filter(v => v !== null).length === 2")
    x, y = _cell_center(pg, 0, 0, 2, 1)
    pg.mouse.click(x, y)
    expect(pg.locator("[data-sweep-status]")).to_have_text(
        re.compile(r"^Opened η \(learning rate\) = 0\.5, "))
    assert rec.page_errors == []


def test_sweep_heat_map_divergence_and_open_a_cell(page: tuple[Page, Recorder],
                                                   artifacts: Any) -> None:
    pg, rec = page
    pg.get_by_label("Max episodes").fill("6")
    _axis(pg, 0, "eta", "log", 1, 400, 3)  # η = 400 diverges at once with the probed Ĵ
    _axis(pg, 1, "weights.W_P.1", "log", 1000, 20000, 2)
    pg.get_by_role("button", name="Run sweep").click()
    expect(pg.locator("[data-sweep-form]")).to_have_attribute("data-sweep-done", "finished",
                                                              timeout=120_000)
    expect(pg.locator("[data-sweep-status]")).to_contain_text("6 / 6 points")
    state = pg.evaluate("() => window.pidlab.sweepState()")
    doc = pg.request.get(f"/api/sweeps/{state['id']}").json()
    assert doc["status"] == "finished" and doc["done"] == 6
    # The axes are the values the server ran (log spacing, the ends exact).
    xs, ys = doc["axes"][0]["values"], doc["axes"][1]["values"]
    assert xs[0] == 1 and xs[-1] == 400 and xs[1] == pytest.approx(math.sqrt(400))
    assert ys == [1000, 20000]
    pg.wait_for_function("() => { const el = document.querySelector('[data-plot=sweep]');"
                         " return el.data && el.data[0].z.flat().filter(v => v !== null).length"
                         " + el.data[2].x.length === 6 }")
    fig = pg.evaluate("() => { const el = document.querySelector('[data-plot=sweep]');"
                      " return {z: el.data[0].z, div: el.data[1].z, dx: el.data[2].x,"
                      " dy: el.data[2].y, types: el.data.map(t => t.type),"
                      " legend: el.data[2].name} }")
    assert fig["types"] == ["heatmap", "heatmap", "scatter"]
    diverged = [r for r in doc["rows"] if r["status"] == "diverged"]
    assert diverged, "η = 400 should diverge"
    assert any(r["status"] != "diverged" for r in doc["rows"])
    for row in doc["rows"]:
        ix, iy = divmod(row["index"], 2)
        if row["status"] == "diverged":
            assert fig["div"][iy][ix] == 1 and fig["z"][iy][ix] is None
        else:  # coloured by log10 of the best cost the server reports
            assert fig["z"][iy][ix] == pytest.approx(math.log10(row["best_cost"]))
            assert fig["div"][iy][ix] is None
    assert sorted(zip(fig["dx"], fig["dy"], strict=True)) == sorted(
        divmod(r["index"], 2) for r in diverged)
    expect(pg.locator("[data-plot=sweep] .legend")).to_contain_text("diverged")
    pg.locator("[data-sweep-panel]").screenshot(path=str(artifacts / "sweep-heat-map.png"))
    # Another metric redraws from the same rows.
    pg.get_by_label("Colour by").select_option(label="Episodes")
    pg.wait_for_function("() => document.querySelector('[data-plot=sweep]').data[0]"
                         ".colorbar.title.text === 'Episodes'")
    # Clicking a cell opens that point as a session: η = xs[0], W_P[pitch] = ys[1].
    x, y = _cell_center(pg, 0, 1, 3, 2)
    pg.mouse.click(x, y)
    expect(pg.get_by_role("status")).to_have_text(re.compile(r"^(converged|max_episodes)$"),
                                                  timeout=60_000)
    pg.wait_for_function("() => window.pidlab.store.get('session') !== null")
    session = pg.evaluate("() => window.pidlab.store.get('session')")
    assert session["request"]["eta"] == xs[0]
    assert session["request"]["weights"]["W_P"][1] == ys[1]
    assert float(pg.get_by_label("η (learning rate)").input_value()) == xs[0]
    point = next(r for r in doc["rows"] if r["index"] == 1)  # ix 0, iy 1
    assert session["best_cost"] == point["best_cost"]  # the same session, bit for bit
    assert rec.page_errors == [] and rec.console_errors == []


def test_sweep_cancel_stops_it(page: tuple[Page, Recorder]) -> None:
    pg, rec = page
    pg.get_by_label("Max episodes").fill("200")
    _axis(pg, 0, "eta", "log", 0.05, 0.5, 10)
    _axis(pg, 1, "weights.W_P.1", "log", 1000, 20000, 10)
    pg.get_by_role("button", name="Run sweep").click()
    expect(pg.locator("[data-sweep-cancel]")).to_be_enabled(timeout=30_000)
    pg.locator("[data-sweep-cancel]").click()
    expect(pg.locator("[data-sweep-form]")).to_have_attribute("data-sweep-done", "stopped",
                                                              timeout=60_000)
    state = pg.evaluate("() => window.pidlab.sweepState()")
    doc = pg.request.get(f"/api/sweeps/{state['id']}").json()
    assert doc["status"] == "stopped" and doc["done"] < 100
    expect(pg.locator("[data-sweep-status]")).to_contain_text(f"{doc['done']} / 100 points")
    assert rec.page_errors == []


def test_learned_gains_vs_baseline_in_one_click(page: tuple[Page, Recorder],
                                                artifacts: Any) -> None:
    pg, rec = page
    run = pg.get_by_role("button", name="Learned gains vs baseline")
    expect(run).to_be_disabled()
    pg.get_by_label("Max episodes").fill("5")
    pg.get_by_role("button", name="Start learning").click()
    expect(pg.get_by_role("status")).to_have_text(re.compile(r"^(converged|max_episodes)$"),
                                                  timeout=60_000)
    expect(run).to_be_enabled(timeout=30_000)
    pg.get_by_label("σ of A (relative)").fill("0.05")
    pg.get_by_label("± delay (samples)").fill("1")
    pg.get_by_label("Samples", exact=True).fill("12")
    run.click()
    expect(pg.locator("[data-robust-form]")).to_have_attribute("data-robust-done", "finished",
                                                               timeout=120_000)
    session = pg.evaluate("() => window.pidlab.store.get('session')")
    study_id = next(u for u in rec.request_urls if "/api/robustness/" in u).split("/")[-2]
    doc = pg.request.get(f"/api/robustness/{study_id}").json()
    learned = doc["request"]["controllers"][0]
    assert learned["Kp"] == session["gains"]["Kp"] and learned["Kd"] == session["gains"]["Kd"]
    assert doc["request"]["controllers"][1]["type"] == session["comparison"]["baseline_controller"]["type"]
    assert doc["request"]["uncertainty"] == {"A": 0.05, "B": 0.1, "delay": 1}
    _check_robust_table(pg, doc)
    _check_boxes(pg, doc)
    pg.locator("[data-robust-panel]").screenshot(path=str(artifacts / "robustness.png"))
    assert rec.page_errors == [] and rec.console_errors == []


def _check_robust_table(page: Page, doc: dict[str, Any]) -> None:
    """The table has a row per controller with the study's samples, stable fraction and
    median input disk margin."""
    rows = page.locator("[data-robust-table] tbody tr")
    expect(rows).to_have_count(len(doc["summary"]))
    for entry in doc["summary"]:
        row = page.locator(f"[data-robust-table] tr[data-controller='{entry['controller']}']")
        assert row.locator("td").first.inner_text() == str(entry["samples"])
        assert float(row.locator("[data-fraction-stable]").get_attribute("data-fraction-stable")) \
            == entry["fraction_stable"]
        median = row.locator("[data-disk-median]").get_attribute("data-disk-median")
        want = entry["disk_margin_input"]["p50"]
        assert (median == "" and want is None) or float(median) == want


def _check_boxes(page: Page, doc: dict[str, Any]) -> list[Any]:
    """A box per controller over its stable samples' input disk margins."""
    page.wait_for_function("() => (document.querySelector('[data-plot=robust]').data || [])"
                           ".length > 0")
    boxes: list[Any] = page.evaluate("() => document.querySelector('[data-plot=robust]').data"
                                     ".map(t => [t.type, t.name, t.y])")
    stable = {e["controller"]: [r["disk_margin_input"] for r in doc["rows"]
                                if r["controller"] == e["controller"]
                                and r["disk_margin_input"] is not None] for e in doc["summary"]}
    assert [[t, name, len(y)] for t, name, y in boxes] == \
        [["box", name, len(y)] for name, y in stable.items()]
    return boxes


def test_a_reload_shows_the_last_robustness_study_again(page: tuple[Page, Recorder]) -> None:
    pg, rec = page
    pg.get_by_label("Max episodes").fill("4")
    pg.get_by_role("button", name="Start learning").click()
    _session_after(pg, None)
    run = pg.get_by_role("button", name="Learned gains vs baseline")
    expect(run).to_be_enabled(timeout=30_000)
    pg.get_by_label("Samples", exact=True).fill("4")
    run.click()
    expect(pg.locator("[data-robust-form]")).to_have_attribute("data-robust-done", "finished",
                                                               timeout=120_000)
    study_id = pg.evaluate("() => JSON.parse(localStorage.getItem('pidlab.lastRobustness')).id")
    doc = pg.request.get(f"/api/robustness/{study_id}").json()
    assert doc["status"] == "finished" and doc["request"]["samples"] == 4
    _check_robust_table(pg, doc)
    boxes = _check_boxes(pg, doc)
    table = pg.locator("[data-robust-table]").inner_text()
    assert rec.page_errors == [] and rec.console_errors == []

    pg.reload()
    wait_ready(pg)
    expect(pg.locator("[data-robust-form]")).to_have_attribute("data-robust-done", "finished")
    assert pg.request.get(f"/api/robustness/{study_id}").json() == doc
    _check_robust_table(pg, doc)
    assert pg.locator("[data-robust-table]").inner_text() == table
    assert _check_boxes(pg, doc) == boxes
    expect(pg.locator("[data-banner]")).to_be_hidden()
    assert rec.page_errors == [] and rec.console_errors == []

    # Deleted on the server: the next reload starts empty, without an error, and forgets it.
    assert pg.request.delete(f"/api/robustness/{study_id}").status == 204
    pg.reload()
    wait_ready(pg)
    pg.wait_for_selector("html[data-grids-restored=true]", state="attached")
    expect(pg.locator("[data-robust-table] tbody tr")).to_have_count(0)
    expect(pg.locator("[data-plot=robust]")).to_have_attribute("data-empty", "No robustness study yet.")
    expect(pg.locator("[data-banner]")).to_be_hidden()
    expect(pg.locator('[data-action-error="robust"]')).to_have_text("")
    assert pg.evaluate("() => localStorage.getItem('pidlab.lastRobustness')") is None
    assert pg.evaluate("() => localStorage.getItem('pidlab.lastSession')") is not None
    assert rec.page_errors == []
