"""The Sweep and Robustness panels in a real Chromium against a real ``pidlab serve`` whose
grid jobs run on its embedded Dask cluster: the heat map fills in, diverged points are drawn
as their own layer, a cell opens as a session, cancel stops, and a finished session's learned
gains are compared with its baseline in one click."""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from typing import Any

import pytest
from playwright.sync_api import Page, expect

from .conftest import Recorder, Server, new_page, open_lab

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
    box = page.locator("[data-plot=sweep] .nsewdrag").first.bounding_box()
    assert box is not None
    return (box["x"] + box["width"] * (ix + 0.5) / nx,
            box["y"] + box["height"] * (1 - (iy + 0.5) / ny))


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
    rows = pg.locator("[data-robust-table] tbody tr")
    expect(rows).to_have_count(2)
    for entry in doc["summary"]:
        row = pg.locator(f"[data-robust-table] tr[data-controller='{entry['controller']}']")
        assert float(row.locator("[data-fraction-stable]").get_attribute("data-fraction-stable")) \
            == entry["fraction_stable"]
        median = row.locator("[data-disk-median]").get_attribute("data-disk-median")
        want = entry["disk_margin_input"]["p50"]
        assert (median == "" and want is None) or float(median) == want
    boxes = pg.evaluate("() => document.querySelector('[data-plot=robust]').data"
                        ".map(t => [t.type, t.name, t.y.length])")
    stable = {e["controller"]: sum(1 for r in doc["rows"] if r["controller"] == e["controller"]
                                   and r["disk_margin_input"] is not None) for e in doc["summary"]}
    assert boxes == [["box", name, n] for name, n in stable.items()]
    pg.locator("[data-robust-panel]").screenshot(path=str(artifacts / "robustness.png"))
    assert rec.page_errors == [] and rec.console_errors == []
