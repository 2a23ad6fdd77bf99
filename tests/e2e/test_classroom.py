"""Teaching-lab parts of the page: the access-code gate, "your name", own sessions, the instructor view."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from .conftest import new_page, wait_ready

pytestmark = pytest.mark.e2e

ACCESS = "class-code-42"
INSTRUCTOR = "teach-me-7"


@pytest.fixture(scope="module")
def classroom(start_server):  # type: ignore[no-untyped-def]
    return start_server({"PIDLAB_ACCESS_CODE": ACCESS, "PIDLAB_INSTRUCTOR_CODE": INSTRUCTOR})


def _enter(page, code: str = ACCESS) -> None:  # type: ignore[no-untyped-def]
    dialog = page.get_by_role("dialog", name="Access code")
    expect(dialog).to_be_visible()
    dialog.get_by_label("Access code").fill(code)
    dialog.get_by_role("button", name="Enter").click()


def _run_short(page) -> None:  # type: ignore[no-untyped-def]
    page.get_by_label("Max episodes").fill("2")
    page.get_by_role("button", name="Start learning").click()
    expect(page.get_by_role("status")).to_have_text(re.compile("^(converged|max_episodes)$"), timeout=60_000)


def test_access_code_is_asked_once_and_sessions_are_per_browser(browser, classroom) -> None:  # type: ignore[no-untyped-def]
    ctx, page, rec = new_page(browser, classroom.url)
    page.goto("/")
    # Nothing but the gate until the code is right.
    _enter(page, "wrong")
    expect(page.get_by_role("dialog").locator(".field-error")).to_be_visible()
    _enter(page)
    wait_ready(page)
    expect(page.get_by_role("dialog")).to_be_hidden()
    page.get_by_label("Your name").fill("Ada")
    page.get_by_role("button", name="Save", exact=True).click()
    expect(page.locator("[data-name-saved]")).to_have_text("saved")
    _run_short(page)
    # The code is remembered (cookie): a reload does not ask again.
    page.reload()
    wait_ready(page)
    expect(page.get_by_role("dialog")).to_be_hidden()
    expect(page.get_by_label("Your name")).to_have_value("Ada")

    # Another browser sees only its own sessions.
    ctx2, page2, _ = new_page(browser, classroom.url)
    page2.goto("/")
    _enter(page2)
    wait_ready(page2)
    page2.get_by_role("tab", name="History").click()
    expect(page2.locator("[data-history-list]")).to_contain_text("No saved sessions")
    page.get_by_role("tab", name="History").click()
    expect(page.locator("[data-history-list] tbody tr")).to_have_count(1)
    assert [u for u in rec.request_urls if "127.0.0.1" not in u and "localhost" not in u] == []
    ctx2.close()
    ctx.close()


def test_instructor_sees_everyone_and_deletes(browser, classroom) -> None:  # type: ignore[no-untyped-def]
    ctx, page, _ = new_page(browser, classroom.url)
    page.goto("/")
    _enter(page)
    wait_ready(page)
    page.get_by_label("Your name").fill("Grace")
    page.get_by_role("button", name="Save", exact=True).click()
    expect(page.locator("[data-name-saved]")).to_have_text("saved")
    _run_short(page)

    ictx, ipage, _ = new_page(browser, classroom.url)
    ipage.goto("/")
    _enter(ipage)
    wait_ready(ipage)
    ipage.get_by_role("tab", name="Instructor").click()
    ipage.get_by_label("Instructor code").fill("nope")
    ipage.get_by_role("button", name="Sign in as instructor").click()
    expect(ipage.locator("[data-instructor-login] .field-error")).to_be_visible()
    ipage.get_by_label("Instructor code").fill(INSTRUCTOR)
    ipage.get_by_role("button", name="Sign in as instructor").click()
    rows = ipage.locator("[data-instructor-list] tbody tr")
    grace = rows.filter(has_text="Grace")
    expect(grace).to_have_count(1)
    assert re.search(r"\d", grace.locator("td.num").last.inner_text())  # best cost
    before = rows.count()
    grace.get_by_role("button", name=re.compile("^Delete")).click()
    expect(rows).to_have_count(before - 1)
    # The student's own history no longer has it.
    page.get_by_role("tab", name="History").click()
    expect(page.locator("[data-history-list]")).to_contain_text("No saved sessions")
    ictx.close()
    ctx.close()
