"""What the page says is true: the measured η boundary beside η, the conventions used, and a
comparison that names its gains and cost and never credits a diverged session (real Chromium)."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import Page, expect

from .conftest import Recorder

pytestmark = pytest.mark.e2e


def _use_eq33(page: Page) -> None:
    page.get_by_role("button", name="Use eq. 33").click()
    expect(page.locator("[data-jhat-editor] input").nth(2)).to_have_value("-0.00029")


def test_measured_boundary_is_shown_next_to_eta(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    _use_eq33(page)
    expect(page.locator("[data-conv-label]")).to_contain_text("heuristic")
    expect(page.locator("[data-conv-label]")).to_contain_text("output")
    box = page.locator("[data-boundary]")
    expect(box.locator("[data-boundary-verdict]")).to_contain_text("Not measured yet")
    with page.expect_response("**/api/convergence/boundary", timeout=60_000) as info:
        page.get_by_role("button", name="Measure boundary").click()
    measured = info.value.json()["measured"]
    verdict = box.locator("[data-boundary-verdict]")
    expect(verdict).to_contain_text("is inside the measured boundary", timeout=20_000)
    assert measured["inside"] is True and measured["diverges_at"] is not None
    # the episode where the next η up diverges, as the server measured it
    expect(verdict).to_contain_text(f"diverges in episode {measured['diverges_at']['episode']}")
    expect(box).to_have_attribute("data-where", "inside")
    # η above the first η that diverged: outside, by the bracket already measured
    page.get_by_label("η (learning rate)").fill(str(measured["diverges_at"]["eta"] * 2))
    expect(verdict).to_contain_text("is outside the measured boundary")
    expect(box).to_have_attribute("data-where", "outside")
    # another setting changed: the measurement no longer holds
    page.get_by_label("Max episodes").fill("7")
    expect(verdict).to_contain_text("measure again")
    assert rec.console_errors == [] and rec.page_errors == []


def test_conventions_are_sent_and_the_comparison_names_gains_and_cost(
        lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    _use_eq33(page)
    page.get_by_label("Integral e_I starts").select_option("t0")
    page.get_by_label("Derivative e_d of").select_option("measurement")
    page.get_by_label("Max episodes").fill("3")
    with page.expect_request("**/api/sessions") as req_info:
        page.get_by_role("button", name="Start learning").click()
    body = req_info.value.post_data_json
    assert body["integral_start"] == "t0" and body["derivative"] == "measurement"
    expect(page.get_by_role("status")).to_have_text(re.compile(r"^(converged|max_episodes)$"),
                                                    timeout=60_000)
    block = page.locator("[data-comparison-block]")
    expect(block).to_be_visible(timeout=30_000)
    expect(block.locator('[data-words="conventions"]')).to_contain_text("t₀")
    expect(block.locator('[data-words="conventions"]')).to_contain_text("measurement")
    expect(block.locator('[data-words="cost-definition"]')).to_contain_text("gains frozen")
    expect(block.locator('[data-words="evaluated-pid"]')).to_contain_text("best gains, frozen")
    expect(block.locator('[data-words="information-baseline"]')).to_contain_text("true plant state")
    expect(block.locator('th[data-column="pid"]')).to_have_text(re.compile(r"PID"))
    expect(block.locator('tr[data-metric="cost"] th')).to_contain_text("Episode cost, gains frozen")
    expect(page.get_by_text("Best cost while learning")).to_be_visible()
    assert rec.console_errors == [] and rec.page_errors == []


def test_a_diverged_session_is_not_credited_as_learned(lab: tuple[Page, Recorder]) -> None:
    page, rec = lab
    _use_eq33(page)
    page.get_by_label("η (learning rate)").fill("10000000")
    page.get_by_label("Max episodes").fill("5")
    page.get_by_role("button", name="Start learning").click()
    expect(page.get_by_role("status")).to_have_text("diverged", timeout=60_000)
    table = page.locator("[data-comparison] table")
    expect(table).to_be_visible(timeout=30_000)
    expect(table).to_have_attribute("data-marks", "false")
    assert table.locator("td.better").count() == 0
    header = table.locator('th[data-column="pid"]')
    expect(header).not_to_contain_text("Learned")
    expect(table.locator("caption")).to_contain_text("learning diverged")
    expect(page.locator('[data-words="evaluated-pid"]')).to_contain_text("learning diverged")
    assert rec.console_errors == [] and rec.page_errors == []
