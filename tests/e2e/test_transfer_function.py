"""The plant picker takes a pasted transfer-function matrix with dead times (real Chromium,
real ``pidlab serve``): MATLAB's tf notation and the textbook one, and the errors at G(s)."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import Page, expect

from .conftest import Recorder

pytestmark = pytest.mark.e2e

MATLAB = ("G = [tf(12.8,[16.7 1],'InputDelay',1) tf(-18.9,[21 1],'InputDelay',3);\n"
          "     tf(6.6,[10.9 1],'InputDelay',7) tf(-19.4,[14.4 1],'InputDelay',3)];")


def _use(page: Page) -> None:
    page.get_by_role("button", name="Use this model").click()


def test_pasted_tf_matrix_becomes_the_plant(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    plant = page.get_by_label("Plant", exact=True)
    plant.select_option(label="Custom transfer-function matrix (with dead times)…")
    g = page.get_by_label("G(s) (outputs × inputs)")
    g.fill(MATLAB)
    page.get_by_label("Δt of G(s), in its time unit").fill("1")
    page.get_by_label("Time unit of G(s)").select_option("min")
    page.get_by_label("Names of the inputs of G(s) (optional, comma separated)").fill("reflux, steam")
    page.get_by_label("Names of the outputs of G(s) (optional, comma separated)").fill("xD, xB")

    def is_describe(r):  # type: ignore[no-untyped-def]
        return r.url.endswith("/api/plants/describe") and r.request.method == "POST"

    with page.expect_response(is_describe) as resp:
        _use(page)
    assert resp.value.status == 200
    sent = resp.value.request.post_data_json["plant"]
    assert sent["type"] == "transfer-function" and sent["time_unit"] == "min"
    assert sent["delay"] == [[1, 3], [7, 3]]
    assert sent["num"] == [[[12.8], [-18.9]], [[6.6], [-19.4]]]
    info = page.locator("[data-plant-info]")
    expect(info).to_contain_text("14 states")
    expect(info).to_contain_text("Δt = 1 min")
    expect(info).to_contain_text("dead times 1 3; 7 3 samples")
    expect(page.get_by_label("W_P xD")).to_be_visible()

    # The textbook notation gives the same model.
    g.fill("12.8 exp(-1s)/(16.7s+1), -18.9 exp(-3s)/(21s+1);\n"
           "6.6 exp(-7s)/(10.9s+1), -19.4 exp(-3s)/(14.4s+1)")
    with page.expect_response(is_describe) as resp:
        _use(page)
    assert resp.value.status == 200
    assert resp.value.request.post_data_json["plant"]["delay"] == [[1, 3], [7, 3]]

    # A parse problem stays on the page, at G(s), naming the element.
    g.fill("12.8 exp(-1s)/(16.7s+1), -18.9 exp(+3s)/(21s+1)")
    _use(page)
    expect(g).to_have_attribute("aria-invalid", "true")
    expect(page.locator(".field", has=g).locator(".field-error")).to_contain_text(
        "Row 1, element 2")

    # The server's refusal of a delay that is not whole samples is shown at G(s) too.
    g.fill("12.8 exp(-1.5s)/(16.7s+1)")
    with page.expect_response(is_describe) as resp:
        _use(page)
    assert resp.value.status == 422
    expect(g).to_have_attribute("aria-invalid", "true")
    expect(page.locator(".field", has=g).locator(".field-error")).to_contain_text("nearest dt")
    # the browser logs the deliberate 422 itself; nothing else may reach the console
    assert [e for e in rec.console_errors if "status of 422" not in e] == [], rec.console_errors


def test_wood_berry_from_the_catalog_probes_and_learns(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    plant = page.get_by_label("Plant", exact=True)
    label = next(o for o in plant.locator("option").all_inner_texts() if "Wood" in o)
    plant.select_option(label=label)
    info = page.locator("[data-plant-info]")
    expect(info).to_contain_text("Δt = 1 min")
    expect(info).to_contain_text("reflux")
    page.get_by_label("Max episodes").fill("5")

    def is_create(r):  # type: ignore[no-untyped-def]
        return r.url.endswith("/api/sessions") and r.request.method == "POST"

    with page.expect_response(is_create) as resp:
        page.get_by_role("button", name="Start learning").click()
    assert resp.value.status in (201, 202), resp.value.text()
    expect(page.get_by_role("status")).to_have_text(re.compile(r"^(converged|max_episodes)$"),
                                                    timeout=90_000)
    assert rec.console_errors == []
