"""Teaching-lab parts of the page: the access-code gate, "your name", own sessions, the instructor view."""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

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


def _named_student(browser, url: str, name: str):  # type: ignore[no-untyped-def]
    ctx, page, rec = new_page(browser, url)
    page.goto("/")
    _enter(page)
    wait_ready(page)
    page.get_by_label("Your name").fill(name)
    page.get_by_role("button", name="Save", exact=True).click()
    expect(page.locator("[data-name-saved]")).to_have_text("saved")
    return ctx, page, rec


def _sign_in_instructor(browser, url: str):  # type: ignore[no-untyped-def]
    ictx, ipage, irec = new_page(browser, url)
    ipage.goto("/")
    _enter(ipage)
    wait_ready(ipage)
    ipage.get_by_role("tab", name="Instructor").click()
    ipage.get_by_label("Instructor code").fill("nope")
    ipage.get_by_role("button", name="Sign in as instructor").click()
    expect(ipage.locator("[data-instructor-login] .field-error")).to_be_visible()
    ipage.get_by_label("Instructor code").fill(INSTRUCTOR)
    ipage.get_by_role("button", name="Sign in as instructor").click()
    expect(ipage.get_by_role("heading", name="The class")).to_be_visible()
    return ictx, ipage, irec


def _student_row(ipage, name: str):  # type: ignore[no-untyped-def]
    return ipage.locator("[data-instructor-list] tbody tr[data-student]").filter(
        has=ipage.locator(".student-name", has_text=re.compile(f"^{re.escape(name)}$")))


def test_instructor_sees_the_class_and_opens_a_students_session(browser, classroom) -> None:  # type: ignore[no-untyped-def]
    ctx, page, _ = _named_student(browser, classroom.url, "Grace")
    _run_short(page)
    expect(page.locator("[data-whose]")).to_contain_text("your session")
    expect(page.locator("[data-whose]")).to_contain_text("Grace")
    grace_best = min(e["cost"] for e in page.request.get(
        f"/api/sessions/{page.locator('[data-session-id]').get_attribute('title')}").json()["episodes"])

    ictx, ipage, _ = _sign_in_instructor(browser, classroom.url)
    row = _student_row(ipage, "Grace")
    expect(row).to_have_count(1)
    assert float(row.locator("[data-best-cost]").inner_text()) == pytest.approx(grace_best, rel=1e-3)
    expect(row.locator("td.num").first).to_have_text("1")
    # a student who joins later appears by itself (live refresh, no click)
    ctx2, page2, _ = _named_student(browser, classroom.url, "Hopper")
    expect(_student_row(ipage, "Hopper")).to_have_count(1, timeout=15_000)
    # filter and sort
    ipage.get_by_label("Filter by name").fill("hop")
    expect(ipage.locator("[data-instructor-list] tbody tr[data-student]")).to_have_count(1)
    ipage.get_by_label("Filter by name").fill("")
    ipage.get_by_role("button", name=re.compile("^Student")).click()
    names = ipage.locator("[data-instructor-list] .student-name").all_inner_texts()
    assert names == sorted(names, key=str.lower)
    expect(ipage.locator('th[aria-sort="ascending"]')).to_contain_text("Student")
    ipage.get_by_role("button", name=re.compile("^Student")).click()
    names = ipage.locator("[data-instructor-list] .student-name").all_inner_texts()
    assert names == sorted(names, key=str.lower, reverse=True)
    # open Grace's session: the Lab says whose it is
    _student_row(ipage, "Grace").get_by_role("button", name="Open Grace's best session").click()
    expect(ipage.get_by_role("tab", name="Lab")).to_have_attribute("aria-selected", "true")
    whose = ipage.locator("[data-whose]")
    expect(whose).to_contain_text("Grace’s session")
    expect(whose).to_have_attribute("data-mine", "false")
    expect(ipage.get_by_role("status")).to_have_text(re.compile("^(converged|max_episodes)$"))
    # the class as CSV, one row per student
    ipage.get_by_role("tab", name="Instructor").click()
    with ipage.expect_download() as dl:
        ipage.get_by_role("link", name="Class CSV").click()
    text = Path(dl.value.path()).read_text(encoding="utf-8")
    table = list(csv.DictReader(io.StringIO(text)))
    grace = next(r for r in table if r["name"] == "Grace")
    assert float(grace["best_cost"]) == pytest.approx(grace_best, rel=1e-9)
    assert int(grace["sessions"]) == 1
    assert "Hopper" in [r["name"] for r in table]
    ctx2.close()
    ictx.close()
    ctx.close()


def test_instructor_bulk_deletes_resets_and_signs_out(browser, start_server) -> None:  # type: ignore[no-untyped-def]
    server = start_server({"PIDLAB_ACCESS_CODE": ACCESS, "PIDLAB_INSTRUCTOR_CODE": INSTRUCTOR})
    actx, apage, _ = _named_student(browser, server.url, "Ada")
    _run_short(apage)
    bctx, bpage, _ = _named_student(browser, server.url, "Babbage")
    _run_short(bpage)
    ictx, ipage, _ = _sign_in_instructor(browser, server.url)
    rows = ipage.locator("[data-instructor-list] tbody tr[data-student]")
    expect(rows).to_have_count(2)
    # bulk delete asks first; Cancel deletes nothing
    _student_row(ipage, "Ada").get_by_label("Select Ada").check()
    ipage.get_by_role("button", name=re.compile("^Delete sessions of 1 student")).click()
    confirm = ipage.locator("[data-class-confirm]")
    expect(confirm).to_contain_text("Delete all 1 session of Ada?")
    confirm.get_by_role("button", name="Cancel").click()
    expect(confirm).to_be_hidden()
    assert apage.request.get("/api/sessions").json() != []
    ipage.get_by_role("button", name=re.compile("^Delete sessions of 1 student")).click()
    confirm.get_by_role("button", name="Yes, delete them").click()
    expect(ipage.locator("[data-class-said]")).to_have_text("Deleted 1 session.")
    expect(_student_row(ipage, "Ada").locator("td.num").first).to_have_text("0")
    apage.get_by_role("tab", name="History").click()
    expect(apage.locator("[data-history-list]")).to_contain_text("No saved sessions")
    bpage.get_by_role("tab", name="History").click()
    expect(bpage.locator("[data-history-list] tbody tr")).to_have_count(1)
    # reset the class: every session and every name, after a confirmation
    ipage.get_by_role("button", name="Reset the class…").click()
    expect(confirm).to_contain_text("deletes all 1 session of 2 students")
    confirm.get_by_role("button", name="Yes, reset the class").click()
    expect(ipage.locator("[data-class-said]")).to_contain_text("1 session deleted, 2 names forgotten")
    expect(ipage.locator("[data-instructor-list]")).to_contain_text("Nobody has run a session")
    assert bpage.request.get("/api/sessions").json() == []
    assert bpage.request.get("/api/me").json()["name"] is None
    # sign out: the form again, and the class routes refuse this browser
    ipage.get_by_role("button", name="Sign out").click()
    expect(ipage.get_by_label("Instructor code")).to_be_visible()
    expect(ipage.locator("[data-instructor-panel]")).to_be_hidden()
    assert ipage.request.get("/api/class").status == 403
    for c in (actx, bctx, ictx):
        c.close()


def test_private_sessions_keep_students_to_their_own(browser, start_server) -> None:  # type: ignore[no-untyped-def]
    server = start_server({"PIDLAB_ACCESS_CODE": ACCESS, "PIDLAB_INSTRUCTOR_CODE": INSTRUCTOR,
                           "PIDLAB_PRIVATE_SESSIONS": "1"})
    actx, apage, _ = _named_student(browser, server.url, "Ada")
    _run_short(apage)
    sid = apage.locator("[data-session-id]").get_attribute("title")
    bctx, bpage, _ = _named_student(browser, server.url, "Bob")
    # Bob's Instructor tab offers only the sign-in; nobody's sessions are listed to him
    bpage.get_by_role("tab", name="Instructor").click()
    expect(bpage.get_by_label("Instructor code")).to_be_visible()
    expect(bpage.locator("[data-instructor-panel]")).to_be_hidden()
    assert bpage.request.get("/api/sessions?all=1").status == 403
    assert bpage.request.get(f"/api/sessions/{sid}").status == 404
    bpage.get_by_role("tab", name="History").click()
    expect(bpage.locator("[data-history-list]")).to_contain_text("No saved sessions")
    # the instructor still sees Ada's
    ictx, ipage, _ = _sign_in_instructor(browser, server.url)
    expect(_student_row(ipage, "Ada").locator("td.num").first).to_have_text("1")
    for c in (actx, bctx, ictx):
        c.close()
