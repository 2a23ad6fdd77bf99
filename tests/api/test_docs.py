"""The project's documents: docs/api.md covers every endpoint, nothing points outside the repo."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from pidlab.api.main import create_app
from pidlab.service.settings import Settings

REPO = Path(__file__).resolve().parents[2]
API_MD = REPO / "docs" / "api.md"
METHODS = ("get", "post", "put", "patch", "delete")
#: "### `GET /api/sessions/{id}`": one section heading per endpoint (path parameters by any name)
HEADING = re.compile(r"`(GET|POST|PUT|PATCH|DELETE) (/[^\s`?]*)`")


def _shape(path: str) -> str:
    """``/api/sessions/{session_id}`` and ``/api/sessions/{id}`` are the same endpoint."""
    return re.sub(r"\{[^}]*\}", "{}", path.rstrip("/") or "/")


def documented_endpoints(text: str) -> set[tuple[str, str]]:
    found = set()
    for line in text.splitlines():
        if line.startswith("#"):
            found |= {(m.lower(), _shape(p)) for m, p in HEADING.findall(line)}
    return found


def openapi_endpoints(tmp_path: Path) -> set[tuple[str, str]]:
    app = create_app(Settings(data_dir=tmp_path))
    schema = app.openapi()
    return {(method, _shape(path)) for path, ops in schema["paths"].items()
            for method in ops if method in METHODS}


def test_every_openapi_endpoint_has_a_section(tmp_path: Path) -> None:
    missing = openapi_endpoints(tmp_path) - documented_endpoints(API_MD.read_text())
    assert not missing, (
        "endpoints without a section in docs/api.md (add a heading `METHOD /path`): "
        + ", ".join(f"{m.upper()} {p}" for m, p in sorted(missing)))


def test_the_check_sees_a_missing_section(tmp_path: Path) -> None:
    # the test above is not vacuous: dropping one heading is noticed
    text = API_MD.read_text().replace("### `GET /api/health`", "### health")
    assert ("get", "/api/health") in openapi_endpoints(tmp_path) - documented_endpoints(text)


def test_every_setting_is_documented() -> None:
    text = API_MD.read_text()
    from pidlab.service.settings import env_name

    missing = [env_name(f) for f in Settings.model_fields if f"`{env_name(f)}`" not in text]
    assert not missing, f"settings missing from docs/api.md: {missing}"


def _tracked_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=False)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return [REPO / name for name in out.stdout.decode().split("\0") if name]


def test_nothing_points_outside_the_repository() -> None:
    # the folder beside the repository that the project must not point into, spelt so
    # that this file itself does not match a grep for it
    beside = "shared" + "/"
    outside = re.compile(re.escape(beside) + r"|/work/|(?<![\w/.])(PAPER|API|CONTAINERS)\.md")
    offenders = []
    for path in _tracked_files():
        if path == Path(__file__) or not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        offenders += [f"{path.relative_to(REPO)}:{i}: {line.strip()}"
                      for i, line in enumerate(text.splitlines(), 1) if outside.search(line)]
    assert not offenders, "references to documents outside the repository:\n" + "\n".join(offenders)


def test_relative_links_in_docs_resolve() -> None:
    link = re.compile(r"\]\(([^)#:]+)(#[^)]*)?\)")
    broken = []
    for doc in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]:
        for target, _ in link.findall(doc.read_text()):
            if not (doc.parent / target).exists():
                broken.append(f"{doc.relative_to(REPO)} -> {target}")
    assert not broken, broken
