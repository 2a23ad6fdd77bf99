"""The Lab teaches: presets that fill the form (the repository's examples), a "start here", why-lines,
hover help, and server messages in the page's words. A real server, a real Chromium."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from playwright.sync_api import expect

from .conftest import new_page, open_lab

pytestmark = pytest.mark.e2e

#: The presets the Lab's form holds completely (issue 12's list, plus the LQR and the probe);
#: the gradient study's presets also set fields the form has no control for (horizon, gradient).
LAB_PRESETS = ("paper-learning", "paper-eq40-gains", "paper-eta-too-large", "paper-wave-10deg-diverges",
               "quadruple-tank-minimum-phase", "quadruple-tank-nonminimum-phase", "paper-lqr",
               "paper-probe")
TERMINAL = re.compile("^(converged|max_episodes|stopped|diverged|failed)$")
EXAMPLES = json.loads((Path(__file__).resolve().parents[2] / "examples" / "presets.json").read_text())


def _presets(page: Any) -> list[dict[str, Any]]:
    r = page.request.get("/api/presets")
    assert r.ok
    presets: list[dict[str, Any]] = r.json()
    # the page offers the repository's examples, in the index's order
    assert [p["id"] for p in presets] == [e["id"] for e in EXAMPLES["presets"]]
    return presets


def _card(page: Any, preset: dict[str, Any]) -> Any:
    return page.locator(f'.preset-card[data-preset-id="{preset["id"]}"]')


def _number(text: str) -> float:
    return float(text.replace(",", "."))


def _close(a: Any, b: Any) -> bool:
    if isinstance(a, list):
        return (isinstance(b, list) and len(a) == len(b)
                and all(_close(x, y) for x, y in zip(a, b, strict=True)))
    if isinstance(a, dict):
        return isinstance(b, dict) and all(k in b and _close(v, b[k]) for k, v in a.items())
    if isinstance(a, (int, float)) and not isinstance(a, bool):
        return isinstance(b, (int, float)) and abs(a - b) <= 1e-9 * max(1.0, abs(a))
    return bool(a == b)


def _check_form(page: Any, body: dict[str, Any], defaults: dict[str, Any]) -> None:
    """The visible form holds the preset's values (and the plant's defaults elsewhere)."""
    plant = body["plant"]
    plant_id = plant if isinstance(plant, str) else plant["id"]
    expect(page.locator("[data-plant-select]")).to_have_value(plant_id)
    scenario = {**defaults["default_scenario"], **body.get("scenario", {})}
    expect(page.get_by_label("Duration [s]")).to_have_value(re.compile(r"\S"))
    assert _number(page.get_by_label("Duration [s]").input_value()) == pytest.approx(scenario["duration"])
    assert _number(page.get_by_label("Control start [s]").input_value()) == pytest.approx(
        scenario["control_start"])
    dist = scenario.get("disturbance") or {"type": "none"}
    expect(page.locator("[data-dist-type]")).to_have_value(dist["type"])
    if dist["type"] == "wave":
        for i, a in enumerate(dist["amplitude"]):
            got = page.locator(f'[data-loc="scenario.disturbance.amplitude.{i}"]:visible').input_value()
            assert _number(got) == pytest.approx(a)
    session = defaults["defaults"]["session"]
    eta = body.get("eta", session.get("eta"))
    assert _number(page.get_by_label("η (learning rate)").input_value()) == pytest.approx(eta)
    episodes = body.get("max_episodes", session.get("max_episodes"))
    assert int(page.get_by_label("Max episodes").input_value()) == episodes
    weights = body.get("weights") or session.get("weights") or {}
    for key, vector in weights.items():
        diag = [row[i] for i, row in enumerate(vector)] if vector and isinstance(vector[0], list) else vector
        for i, w in enumerate(diag):
            assert _number(page.locator(f'[data-loc="weights.{key}.{i}"]').input_value()) == pytest.approx(w)
    jac = body.get("jacobian", "probe")
    source = page.locator("[data-jhat-source]")
    if isinstance(jac, list):
        for i, row in enumerate(jac):
            for j, v in enumerate(row):
                cell = page.locator(f'[data-jhat-editor] [data-loc="jacobian.{i}.{j}"]')
                assert _number(cell.input_value()) == pytest.approx(v, rel=1e-6)
        expect(source).to_contain_text("preset")
    else:
        expect(source).to_contain_text("the server runs the default probe")


def test_each_preset_fills_the_form_and_start_runs_it(lab: Any) -> None:
    page, rec = lab
    presets = _presets(page)
    cards = page.locator(".preset-card")
    expect(cards).to_have_count(len(presets))
    for preset in presets:
        expect(_card(page, preset).locator(".preset-title")).to_have_text(preset["title"])
    for preset in [p for p in presets if p["id"] in LAB_PRESETS]:
        body = preset["body"]
        plant = body["plant"]
        plant_doc = page.request.post("/api/plants/describe", data={"plant": plant}).json()
        _card(page, preset).locator(".preset-use").click()
        expect(_card(page, preset)).to_have_attribute("data-active", "true")
        note = page.locator("[data-preset-note]")
        expect(note).to_contain_text(preset["title"])
        expect(note).to_contain_text(preset["description"])
        if preset["kind"] == "session":
            _check_form(page, body, plant_doc)
            with page.expect_request(lambda r: r.url.endswith("/api/sessions") and r.method == "POST") as req:
                page.get_by_role("button", name="Start learning").click()
            sent = req.value.post_data_json
            # the request the page sends is the preset's body (the form adds defaults only)
            for key, value in body.items():
                assert _close(value, sent[key]), (preset["id"], key, value, sent.get(key))
            status = page.locator("[data-status]")
            expect(status).to_have_text(TERMINAL, timeout=180_000)
            if preset["id"] in ("paper-eta-too-large", "paper-wave-10deg-diverges"):
                expect(status).to_have_text("diverged")  # what the preset says it shows
            else:
                expect(status).not_to_have_text(re.compile("diverged|failed"))
        elif preset["kind"] == "simulation":
            _check_form(page, {k: v for k, v in body.items() if k in ("plant", "scenario")}, plant_doc)
            if preset["id"] == "paper-eq40-gains":
                expect(page.locator("[data-init-gains]")).to_have_value("eq40")
            with page.expect_request(lambda r: r.url.endswith("/api/simulations")
                                     and r.method == "POST") as req:
                note.get_by_role("button", name="Run this simulation").click()
            assert req.value.post_data_json == body  # exactly the example file's request
            expect(note.locator("[data-sim-status]")).to_have_attribute("data-sim-status", "ok")
            expect(note.locator("[data-sim-status]")).to_contain_text("stable")
        else:  # the probe preset: its pulses in the probe form
            for key in ("u0", "delta_u"):
                for i, v in enumerate(body[key]):
                    cell = page.locator(f'[data-probe-form] [data-loc="{key}.{i}"]')
                    assert _number(cell.input_value()) == v
            assert _number(page.get_by_label("Settle time [s]").input_value()) == body["settle_time"]
            assert _number(page.get_by_label("Spacing [s]").input_value()) == body["spacing"]
            with page.expect_request(lambda r: r.url.endswith("/api/probes") and r.method == "POST") as req:
                note.get_by_role("button", name="Run this probe").click()
            assert req.value.post_data_json == body
            expect(page.locator("[data-jhat-source]")).to_contain_text("probe")
    assert rec.page_errors == [] and rec.console_errors == []


def test_a_cards_reset_brings_back_the_plants_defaults(lab: Any) -> None:
    page, _ = lab
    presets = {p["id"]: p for p in _presets(page)}
    big = presets["paper-eta-too-large"]
    defaults = page.request.get("/api/plants/catamaran").json()["defaults"]["session"]
    _card(page, big).locator(".preset-use").click()
    expect(page.get_by_label("η (learning rate)")).to_have_value("50")
    _card(page, big).get_by_role("button", name=re.compile("^Reset")).click()
    expect(page.get_by_label("η (learning rate)")).to_have_value(str(defaults["eta"]).removesuffix(".0"))
    expect(_card(page, big)).to_have_attribute("data-active", "false")
    expect(page.locator("[data-jhat-source]")).to_contain_text("the server runs the default probe")
    # the Learning card's own reset: weights and η only
    page.get_by_label("η (learning rate)").fill("7")
    page.get_by_role("button", name="Reset weights and η").click()
    assert _number(page.get_by_label("η (learning rate)").input_value()) == pytest.approx(defaults["eta"])


def test_start_here_why_lines_and_hover_help(lab: Any) -> None:
    page, _ = lab
    start = page.get_by_role("region", name="Start here")
    expect(start).to_be_visible()
    steps = start.locator("[data-start-steps] li")
    expect(steps).to_have_count(4)
    for i, word in enumerate(["Plant", "Probe", "Learning", "Results"]):
        expect(steps.nth(i)).to_contain_text(word)
    whys = page.locator('[data-view="lab"] .why')
    expect(whys).to_have_count(4)
    for i in range(4):
        expect(whys.nth(i)).to_contain_text(re.compile(r"^Why: \w"))
    for name, words in [("What is Ĵ?", "∂y(t+1)/∂u(t)"), ("What are the weights W?", "½ eᵀ W e"),
                        ("What is η?", "scales every gain correction"), ("What is ρ?", "spectral radius"),
                        ("What is the learning-rate boundary?", "largest η")]:
        help_button = page.get_by_role("button", name=name)
        tip_id = help_button.get_attribute("aria-describedby")
        tip = page.locator(f"#{tip_id}")
        expect(tip).to_have_attribute("role", "tooltip")
        expect(tip).to_contain_text(words)
        expect(tip).to_be_hidden()
        help_button.hover()
        expect(tip).to_be_visible()
        page.mouse.move(0, 0)
        expect(tip).to_be_hidden()
        help_button.focus()  # keyboard users get it too
        expect(tip).to_be_visible()
        help_button.blur()
    # the η field itself is described by its help, for a screen reader
    described = page.get_by_label("η (learning rate)").get_attribute("aria-describedby") or ""
    assert "tip-eta" in described.split()


def test_server_messages_use_the_pages_words(browser: Any, server: Any) -> None:
    ctx, page, rec = new_page(browser, server.url)
    open_lab(page, rec)
    duration = page.get_by_label("Duration [s]").input_value()
    cases = [
        ("Control start [s]", "99", f"Control start must be between 0 and the duration ({duration} s)."),
        ("Max episodes", "0", "Max episodes must be at least 1."),
        ("η (learning rate)", "0", "η (learning rate) must be positive."),
    ]
    for label, bad, words in cases:
        field = page.get_by_label(label)
        good = field.input_value()
        field.fill(bad)
        page.get_by_role("button", name="Start learning").click()
        error = page.locator(".field-error").first
        expect(error).to_have_text(words)
        text = " | ".join(page.locator(".field-error, [data-action-error]").all_inner_texts())
        for raw in ("Control_start", "control_start", "Max_episodes", "max_episodes", "Eta ", "scenario."):
            assert raw not in text, (raw, text)
        field.fill(good)
    ctx.close()
