"""Cold first load of the dashboard, to the page's own ready signal, in a real Chromium.

Starts a real ``pidlab serve``, then for each run launches Chromium with a fresh, empty
profile (no HTTP cache, no V8 code cache) and opens ``/``. The time is the page's own
``performance.mark("pidlab:ready")`` (set once the plants are loaded and every form is
filled; the browser tests wait for the same signal as ``html[data-ready=true]``), measured
from navigation start. Plotly is prefetched (``<link rel=prefetch>``) and run only after
ready (empty plots are drawn by CSS), so the page also marks ``pidlab:plotly`` when Plotly
has run and any waiting plot is drawn: "with plots". Three variants, measured in the same run:

- ``page``:        the page as shipped (the pinned Plotly partial bundle of frontend/vendor);
- ``page+full``:   the same page with the full Plotly bundle put in its place (from the
                   Python ``plotly`` package when it is installed: what the page loaded before);
- ``plotly only``: a blank page that loads nothing but the pinned bundle (its parse and
                   evaluation, the floor under any page that uses it).

Prints the median and range of each and the ratios; the goal is ``page`` ≤ 1.0 s on a
2-core machine.

    python bench/page_load.py [--runs 5] [--chromium /usr/bin/chromium]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path

from playwright.sync_api import Page, Route, sync_playwright

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
GOAL_MS = 1000.0


def pinned_bundle() -> str:
    html = (ROOT / "frontend" / "index.html").read_text()
    match = re.search(r'(?:src|href)="/vendor/(plotly-[^"]+\.min\.js)"', html)
    if not match:
        raise SystemExit("index.html loads no /vendor/plotly-*.min.js")
    return match.group(1)


def full_bundle() -> Path | None:
    """The full plotly.js the Python ``plotly`` package ships, if it is installed."""
    spec = importlib.util.find_spec("plotly")
    for folder in (spec.submodule_search_locations or []) if spec else []:
        path = Path(folder) / "package_data" / "plotly.min.js"
        if path.is_file():
            return path
    return None


def _free_port() -> int:
    with contextlib.closing(socket.socket()) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def serve() -> Iterator[str]:
    port = _free_port()
    with tempfile.TemporaryDirectory(prefix="pidlab-bench-") as data:
        path = os.pathsep.join(filter(None, [str(ROOT / "backend"), os.environ.get("PYTHONPATH")]))
        env = {**os.environ, "PIDLAB_DATA_DIR": data, "PYTHONPATH": path}
        proc = subprocess.Popen([sys.executable, "-m", "pidlab", "serve", "--port", str(port)],
                                cwd=data, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        url = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + 90
            while True:
                try:
                    with urllib.request.urlopen(f"{url}/api/health", timeout=2):
                        break
                except OSError:
                    if proc.poll() is not None or time.monotonic() > deadline:
                        raise SystemExit("pidlab serve did not start") from None
                    time.sleep(0.1)
            yield url
        finally:
            proc.terminate()
            proc.wait(timeout=10)


def cold_load(chromium: str, url: str, prepare: Callable[[Page], None], ready_js: str,
              marks: dict[str, list[float]] | None = None) -> float:
    """Milliseconds from navigation start to the ready signal, in a brand-new profile.

    ``marks`` collects the page's own milestones (``pidlab:start``: Plotly and the modules
    evaluated, ``pidlab:access``, ``pidlab:ready``) when given.
    """
    with tempfile.TemporaryDirectory(prefix="pidlab-profile-") as profile, sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(profile, executable_path=chromium, args=ARGS,
                                                    viewport={"width": 1440, "height": 900})
        try:
            page = ctx.new_page()
            prepare(page)
            page.goto(url)
            page.wait_for_function(ready_js, timeout=30_000)
            if marks is not None:
                page.wait_for_function(PAGE_WITH_PLOTS, timeout=30_000)
                marks.setdefault("with plots", []).append(float(page.evaluate(PAGE_WITH_PLOTS)))
                for entry in page.evaluate("() => performance.getEntriesByType('mark')"
                                           ".map(m => [m.name, m.startTime])"):
                    marks.setdefault(entry[0], []).append(float(entry[1]))
            return float(page.evaluate(ready_js))
        finally:
            ctx.close()


PAGE_READY = "() => performance.getEntriesByName('pidlab:ready')[0]?.startTime"
PAGE_WITH_PLOTS = ("() => performance.getEntriesByName('pidlab:plotly').length &&"
                   " Math.max(...['pidlab:ready', 'pidlab:plotly'].map("
                   "n => performance.getEntriesByName(n)[0]?.startTime ?? NaN))")
BLANK_READY = "() => window.Plotly && performance.getEntriesByName('plotly:loaded')[0]?.startTime"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--chromium", default=os.environ.get("PIDLAB_CHROMIUM", "/usr/bin/chromium"))
    args = ap.parse_args()
    bundle = pinned_bundle()
    full = full_bundle()
    pinned_bytes = (ROOT / "frontend" / "vendor" / bundle).stat().st_size

    def as_is(page: Page) -> None:
        pass

    def with_full(page: Page) -> None:
        assert full is not None
        body = full.read_bytes()
        page.route(f"**/vendor/{bundle}", lambda route: route.fulfill(
            body=body, content_type="text/javascript"))

    def blank(page: Page) -> None:
        html = (f'<!doctype html><script src="/vendor/{bundle}"></script>'
                "<script>performance.mark('plotly:loaded')</script>")

        def fulfill(route: Route) -> None:
            route.fulfill(body=html, content_type="text/html")

        page.route("**/blank.html", fulfill)

    variants: list[tuple[str, str, Callable[[Page], None], str]] = [("page", "/", as_is, PAGE_READY)]
    if full is not None:
        variants.append(("page+full", "/", with_full, PAGE_READY))
    variants.append(("plotly only", "/blank.html", blank, BLANK_READY))

    with serve() as url:
        cold_load(args.chromium, url + "/", as_is, PAGE_READY)  # warm the server, not the browser
        times: dict[str, list[float]] = {name: [] for name, *_ in variants}
        page_marks: dict[str, list[float]] = {}
        full_marks: dict[str, list[float]] = {}
        for _ in range(args.runs):  # interleaved, so drift on a shared machine hits all alike
            for name, path, prepare, ready in variants:
                marks = page_marks if name == "page" else full_marks if name == "page+full" else None
                times[name].append(cold_load(args.chromium, url + path, prepare, ready, marks))

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"cold first load to ready, {args.runs} runs each, fresh Chromium profile per run "
          f"({os.cpu_count()} CPUs, load average {load:.1f} at the end)")
    print(f"  pinned bundle: {bundle} ({pinned_bytes / 1e6:.2f} MB)")
    if full is not None:
        print(f"  full bundle:   {full} ({full.stat().st_size / 1e6:.2f} MB)")
    else:
        print("  full bundle:   not available (the Python plotly package is not installed)")
    med = {name: statistics.median(ts) for name, ts in times.items()}
    for name, ts in times.items():
        print(f"  {name:<12} median {med[name]:7.0f} ms   range {min(ts):6.0f}–{max(ts):6.0f} ms")
    for name, marks in (("page", page_marks), ("page+full", full_marks)):
        if marks:
            steps = "  ".join(f"{m} {statistics.median(ts):.0f}" for m, ts in marks.items())
            print(f"  {name} milestones, medians in ms: {steps}")
    if "page+full" in med:
        with_plots = statistics.median(page_marks["with plots"])
        plots_ratio = statistics.median(full_marks["with plots"]) / with_plots
        print(f"  full bundle / pinned bundle, page ready: {med['page+full'] / med['page']:.2f}×;"
              f" with plots: {plots_ratio:.2f}×")
    print(f"  page / plotly-only baseline: {med['page'] / med['plotly only']:.2f}×")
    verdict = "meets" if med["page"] <= GOAL_MS else "MISSES"
    plots = statistics.median(page_marks["with plots"])
    print(f"  goal ≤ {GOAL_MS:.0f} ms cold load to ready: {verdict} ({med['page']:.0f} ms;"
          f" with plots {plots:.0f} ms)")


if __name__ == "__main__":
    main()
