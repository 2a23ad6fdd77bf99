"""Watching a session learn in a real Chromium: steps drawn as they arrive, pace, pause, skip,
one POST and one WebSocket per session, the diverging episode drawn, an episode replayed."""

from __future__ import annotations

import json
import re
from typing import Any
from urllib.parse import parse_qs, urlsplit

import pytest
from playwright.sync_api import Page, expect

from .conftest import Recorder

pytestmark = pytest.mark.e2e

ENDED = re.compile(r"^(converged|max_episodes)$")


def _frames(rec: Recorder) -> list[dict[str, Any]]:
    return [json.loads(f) for f in rec.ws_frames]


def _streams(rec: Recorder) -> list[str]:
    return [u for u in rec.request_urls if u.startswith("ws") and "/stream" in u]


def _trace_names(page: Page, plot: str) -> list[str]:
    return page.evaluate(
        f"() => (document.querySelector('[data-plot={plot}]').data || []).map(t => t.name)")


def test_default_pace_shows_steps_then_episodes_one_post_one_socket(
        lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    before = len(rec.request_urls)
    expect(page.get_by_label("Pace")).to_have_value("lab")
    page.get_by_role("button", name="Start learning").click()
    status = page.get_by_role("status")
    expect(status).to_have_text("running", timeout=15_000)
    # the first episode is drawn step by step: the outputs plot's current episode grows
    lengths: list[int] = []
    for _ in range(40):
        n = page.evaluate(
            "() => { const d = document.querySelector('[data-plot=outputs]').data || [];"
            " const t = d.find(x => /^episode 1$/.test(x.name)); return t ? t.x.length : 0 }")
        lengths.append(n)
        if len({x for x in lengths if 0 < x < 300}) >= 3:
            break
        page.wait_for_timeout(100)
    partial = sorted({x for x in lengths if 0 < x < 300})
    assert len(partial) >= 2, lengths  # seen part-drawn, more than once, growing
    # pause: the page says so and the button offers Resume
    pause = page.get_by_role("button", name="Pause")
    pause.click()
    expect(page.get_by_role("button", name="Resume")).to_have_attribute("aria-pressed", "true")
    page.get_by_role("button", name="Resume").click()
    # skip to the end: everything arrives at once, the comparison is shown
    page.get_by_role("button", name="Skip to end").click()
    expect(status).to_have_text(ENDED, timeout=30_000)
    expect(page.locator("[data-comparison] table")).to_be_visible()
    # after the end (redraws are batched): the best gains' fixed run against the baseline
    page.wait_for_function(
        "() => (document.querySelector('[data-plot=outputs]').data || [])"
        ".some(t => t.name.startsWith('PID best gains, fixed'))")
    assert "LQR" in _trace_names(page, "outputs")
    # one POST, one WebSocket, no simulations and no GET of the session document
    urls = rec.request_urls[before:]
    paths = [urlsplit(u).path for u in urls]
    assert paths.count("/api/sessions") == 1
    assert not any(p.startswith("/api/simulations") for p in paths), paths
    sid = next(f["id"] for f in _frames(rec) if f.get("type") == "start")
    assert f"/api/sessions/{sid}" not in paths
    streams = _streams(rec)
    assert len(streams) == 1 and parse_qs(urlsplit(streams[0]).query)["pace"] == ["lab"]
    kinds = {f["type"] for f in _frames(rec)}
    assert {"start", "step", "episode", "end"} <= kinds
    assert rec.console_errors == [] and rec.page_errors == []


def test_diverging_episode_is_drawn_and_marked(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    page.get_by_label("Pace").select_option("instant")
    page.get_by_label("Amplitude bow foil").fill("10")
    page.get_by_label("Amplitude stern foil").fill("10")
    page.get_by_role("button", name="Use eq. 33").click()
    page.get_by_role("button", name="Start learning").click()
    expect(page.get_by_role("status")).to_have_text("diverged", timeout=30_000)
    note = page.locator("[data-diverged-note]")
    expect(note).to_contain_text("diverged")
    expect(note).to_contain_text("at t = ")
    div = next(f for f in _frames(rec) if f.get("type") == "diverged")
    page.wait_for_function(
        "(name) => (document.querySelector('[data-plot=cost]').data || []).some(t => t.name === name)",
        arg=f"diverged (episode {div['index']})")
    name = f"episode {div['index']} (diverged)"
    page.wait_for_function(  # the outputs plot draws in a task of its own
        "(name) => (document.querySelector('[data-plot=outputs]').data || [])"
        ".some(t => t.name === name)", arg=name)
    outputs = page.evaluate(
        "() => document.querySelector('[data-plot=outputs]').data"
        ".map(t => [t.name, t.x.length, t.x[t.x.length - 1]])")
    drawn = [o for o in outputs if o[0] == name]
    assert drawn and drawn[0][1] == len(div["t"]) and drawn[0][2] == div["t"][-1]
    expect(page.locator('[data-summary="cost"]')).to_contain_text("diverged")
    assert rec.page_errors == []


def test_replay_an_episode_of_a_finished_session(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    page.get_by_label("Pace").select_option("instant")
    page.get_by_label("Max episodes").fill("5")
    page.get_by_role("button", name="Start learning").click()
    expect(page.get_by_role("status")).to_have_text(ENDED, timeout=30_000)
    slider = page.get_by_label("Replay episode")
    expect(slider).to_be_visible()
    slider.fill("3")
    page.get_by_role("button", name="Play").click()
    page.wait_for_function(
        "() => (document.querySelector('[data-plot=outputs]').data || [])"
        ".some(t => t.name === 'replay: episode 3')")
    streams = _streams(rec)
    assert len(streams) == 2 and parse_qs(urlsplit(streams[1]).query)["episode"] == ["3"]
    paths = [urlsplit(u).path for u in rec.request_urls]
    assert not any(p.startswith("/api/simulations") for p in paths)
    assert rec.page_errors == []


def test_streamed_points_move_the_traces_without_redrawing_the_figures(
        lab: tuple[Page, Recorder]) -> None:
    """While a session streams, new samples and new episodes are added to the plots' traces, not
    drawn as new figures: the current episode's trace grows many times between two calls of
    Plotly.react on its plot (counted at Plotly's door), and so does the cost plot's."""
    page, rec = lab
    page.evaluate("""() => {
      const w = window.__watch = {
        on: false, stop: false, full: { outputs: 0, cost: 0 }, lengths: { outputs: [], cost: [] },
      };
      const react = window.Plotly.react;
      window.Plotly.react = function (el, ...rest) {
        const key = el && el.dataset && el.dataset.plot;
        if (w.on && key in w.full) w.full[key] += 1;
        return react.call(this, el, ...rest);
      };
      const sample = () => {
        const out = document.querySelector('[data-plot=outputs]').data || [];
        const ep2 = out.find((t) => t.name === 'episode 2');
        if (ep2 && ep2.x.length < 300) w.on = true;  // from the second episode's first step
        if (w.on) {
          w.lengths.outputs.push(ep2 ? ep2.x.length : -1);
          const cost = document.querySelector('[data-plot=cost]').data || [];
          w.lengths.cost.push(cost.length ? cost[0].x.length : 0);
        }
        if (!w.stop) requestAnimationFrame(sample);
      };
      requestAnimationFrame(sample);
    }""")
    page.get_by_role("button", name="Start learning").click()
    page.wait_for_function(
        "() => (document.querySelector('[data-plot=cost]').data || [{x: []}])[0].x.length >= 12",
        timeout=60_000)
    got = page.evaluate("() => { window.__watch.stop = true; return window.__watch; }")
    grew = sorted({n for n in got["lengths"]["outputs"] if 0 < n < 300})
    points = sorted(set(got["lengths"]["cost"]))
    # the second episode was seen part-drawn at many lengths, the cost plot at many episodes ...
    assert len(grew) >= 6, grew
    assert len(points) >= 8, points
    # ... with far fewer full draws of either figure (a new structure or new axis ranges)
    assert got["full"]["outputs"] * 3 <= len(grew), (got["full"], grew)
    assert got["full"]["cost"] * 3 <= len(points), (got["full"], points)
    # the legend names the traces drawn (it follows the episode numbers without a full draw)
    page.wait_for_function("""() => {
      const el = document.querySelector('[data-plot=outputs]');
      const names = el.data.filter((t) => t.showlegend !== false).map((t) => t.name);
      const shown = [...el.querySelectorAll('.legend .traces .legendtext')].map((t) => t.textContent);
      return names.length > 1 && JSON.stringify(names) === JSON.stringify(shown);
    }""")
    page.get_by_role("button", name="Skip to end").click()
    expect(page.get_by_role("status")).to_have_text(ENDED, timeout=30_000)
    assert rec.console_errors == [] and rec.page_errors == []


def test_gains_plot_follows_the_learning_sample_by_sample(lab: tuple[Page, Recorder]) -> None:
    """The step frames' gains are drawn as they arrive: episode k's samples at k − 1 + t/T on
    the gains plot's episode axis (T the baseline's span), the gains each episode ended with
    at x = k. Checked against the frames the page received."""
    page, rec = lab
    page.get_by_role("button", name="Start learning").click()
    # part-way through the first episode: the gains plot already shows it learning
    page.wait_for_function(
        "() => { const d = document.querySelector('[data-plot=gains]').data;"
        " return d && d[0].x.some((x) => x > 0.2 && x < 1); }", timeout=30_000)
    page.wait_for_function(
        "() => (document.querySelector('[data-plot=cost]').data || [{x: []}])[0].x.length >= 2",
        timeout=60_000)
    page.get_by_role("button", name="Skip to end").click()
    expect(page.get_by_role("status")).to_have_text(ENDED, timeout=30_000)
    frames = _frames(rec)
    n = next(f["n_episodes"] for f in frames if f["type"] == "end")
    # (redraws are batched: the last one may come a little after the end)
    page.wait_for_function(
        "(n) => { const d = document.querySelector('[data-plot=gains]').data;"
        " return d && d[0].x[d[0].x.length - 1] === n; }", arg=n)
    x, y = page.evaluate(
        "() => { const t = document.querySelector('[data-plot=gains]').data[0]; return [t.x, t.y]; }")
    start = next(f for f in frames if f["type"] == "start")
    span = start["baseline"]["t"][-1]
    # every sample the frames carried, as (x, K_P[0][0]); and each episode's end
    samples = {}
    for f in frames:
        if f["type"] == "step" and f.get("gains"):
            for t, kp in zip(f["t"], f["gains"]["Kp"], strict=True):
                samples[f["episode"] - 1 + min(1.0, t / span)] = kp[0][0]
    ends = {f["index"]: f["gains"]["Kp"][0][0] for f in frames if f["type"] == "episode"}
    assert len(samples) >= 300  # the first two episodes came step by step, with their gains
    assert x == sorted(x)
    inside = [(a, b) for a, b in zip(x, y, strict=True) if a != round(a)]
    # many points inside each of the first two episodes, each one a sample the frames carried
    assert sum(1 for a, _ in inside if 0 < a < 1) >= 10
    assert sum(1 for a, _ in inside if 1 < a < 2) >= 10
    for a, b in inside:
        near = min(samples, key=lambda s: abs(s - a))
        assert abs(near - a) < 1e-9 and b == pytest.approx(samples[near], rel=1e-6, abs=1e-12)
    # and every episode's end, at its index (the episodes skipped to arrive without steps)
    at = {a: b for a, b in zip(x, y, strict=True) if a == round(a)}
    for k, kp in ends.items():
        assert at[k] == pytest.approx(kp, rel=1e-6, abs=1e-12)
    assert rec.console_errors == [] and rec.page_errors == []
