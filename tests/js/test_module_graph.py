"""index.html preloads the page's whole module graph (``<link rel=modulepreload>``).

Without a preload the browser meets a module only when it has parsed the one that imports
it, one import level at a time: the three modules that were missing here arrived about 150 ms
after the rest on a cold load (bench/page_load.py), a sixth of the page's time to ready.
"""

from __future__ import annotations

import re
from pathlib import Path

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"
IMPORT = re.compile(r'^\s*(?:import\b[^;]*?\bfrom\s*|import\s*|\}\s*from\s*)"(\.{1,2}/[^"]+\.js)"', re.M)


def _graph(entry: str) -> set[str]:
    """Every module reachable from ``entry`` by static imports, as paths under frontend/."""
    seen: set[str] = set()
    todo = [entry]
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        text = (FRONTEND / module).read_text()
        for spec in IMPORT.findall(text):
            todo.append((FRONTEND / module).parent.joinpath(spec).resolve().relative_to(FRONTEND)
                        .as_posix())
    return seen


def test_every_module_the_page_imports_is_preloaded() -> None:
    html = (FRONTEND / "index.html").read_text()
    entry = re.search(r'<script type="module" src="([^"]+)"', html)
    assert entry, "index.html has no module script"
    preloaded = set(re.findall(r'<link rel="modulepreload" href="([^"]+)"', html))
    graph = _graph(entry.group(1))
    assert len(graph) > 20  # the walk found the imports (app.js alone imports a dozen)
    assert graph - {entry.group(1)} - preloaded == set()
    assert preloaded - graph == set(), "preloads of modules the page does not import"
