"""``/api/presets`` serves ``examples/``, and every preset does what its description promises.

The promises come from docs/paper.md (§7: the cost falls more than tenfold, eq. 40's gains
close a stable loop, a = 10° diverges) and from the preset's own text (η too large diverges);
each preset is POSTed to a real server and its outcome checked.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest

from .support import REPO, wait_until_done

EXAMPLES = REPO / "examples"
INDEX = json.loads((EXAMPLES / "presets.json").read_text())["presets"]
ROUTES = {"probe": "/api/probes", "simulation": "/api/simulations", "session": "/api/sessions"}


def _cost_falls_tenfold(doc: dict[str, Any]) -> None:
    costs = [e["cost"] for e in doc["episodes"]]
    assert len(costs) == 52 and doc["status"] != "diverged", doc["reason"]
    assert min(costs) < costs[0] / 10, (costs[0], min(costs))


def _diverges(doc: dict[str, Any]) -> None:
    assert doc["status"] == "diverged", doc["reason"]
    assert "unstable" in doc["reason"]
    # the best gains are kept: the best cost is one of the episodes before the divergence
    assert doc["best_cost"] == min(e["cost"] for e in doc["episodes"])


def _stable(doc: dict[str, Any]) -> None:
    assert doc["status"] == "ok", doc.get("reason")


def _learns(doc: dict[str, Any]) -> None:
    assert doc["status"] in ("converged", "max_episodes"), doc["reason"]
    assert doc["best_cost"] <= doc["episodes"][0]["cost"]


def _probes(doc: dict[str, Any]) -> None:
    # §6: the probe reproduces eq. 33 (×100) to the 4th decimal
    eq33 = [[0.0083, 0.0064], [-0.0290, 0.0371]]
    for row, ref in zip(doc["jacobian"], eq33, strict=True):
        for value, expected in zip(row, ref, strict=True):
            assert abs(100 * value - expected) <= 1e-4


def _matches_one_step(doc: dict[str, Any]) -> None:
    # horizon "auto" on a plant without dead time reads every pair at h = 1 (§11)
    _learns(doc)
    assert doc["gradient"]["horizon"] == [[1, 1], [1, 1]]


def _converges(doc: dict[str, Any]) -> None:
    assert doc["status"] == "converged", doc["reason"]


def _beats_lqr_baseline(doc: dict[str, Any]) -> None:
    # §11: on Wood–Berry the delay-aware learners converge and end below the LQR's IAE
    _converges(doc)
    comp = doc["comparison"]
    assert sum(comp["pid"]["iae"]) < sum(comp["baseline"]["iae"]), comp


def _refused_no_one_step_gradient(doc: dict[str, Any]) -> None:
    assert doc["status_code"] == 422
    assert doc["detail"][0]["loc"][:3] == ["body", "probe", "horizon"]
    assert "within one sample: it has a dead time" in doc["detail"][0]["msg"]


#: What each preset promises (every id of the index has exactly one).
PROMISES: dict[str, Callable[[dict[str, Any]], None]] = {
    "paper-learning": _cost_falls_tenfold,
    "paper-eq40-gains": _stable,
    "paper-eta-too-large": _diverges,
    "paper-wave-10deg-diverges": _diverges,
    "quadruple-tank-minimum-phase": _learns,
    "quadruple-tank-nonminimum-phase": _learns,
    "paper-lqr": _stable,
    "paper-probe": _probes,
    "gradient-catamaran-one-step": _cost_falls_tenfold,
    "gradient-catamaran-horizon": _matches_one_step,
    "gradient-catamaran-impulse": _cost_falls_tenfold,
    "gradient-tank-p-plus-one-step": _converges,
    "gradient-tank-p-plus-horizon": _matches_one_step,
    "gradient-tank-p-plus-impulse": _converges,
    "gradient-wood-berry-one-step": _refused_no_one_step_gradient,
    "gradient-wood-berry-horizon": _beats_lqr_baseline,
    "gradient-wood-berry-impulse": _beats_lqr_baseline,
    "wood-berry-lqr": _stable,
    "wood-berry-lqg": _stable,
}
#: Presets whose promise is a refusal (the request is a 422 by design).
REFUSED = {"gradient-wood-berry-one-step"}
SLOW = {"paper-learning", "paper-wave-10deg-diverges", "quadruple-tank-minimum-phase",
        "gradient-catamaran-one-step", "gradient-catamaran-horizon", "gradient-catamaran-impulse",
        "gradient-tank-p-plus-impulse"}


def test_the_list_is_exactly_the_index(client: httpx.Client) -> None:
    r = client.get("/api/presets")
    assert r.status_code == 200
    got = r.json()
    assert [p["id"] for p in got] == [e["id"] for e in INDEX]
    assert set(PROMISES) == {e["id"] for e in INDEX}
    for preset, entry in zip(got, INDEX, strict=True):
        spec = json.loads((EXAMPLES / entry["file"]).read_text())
        assert spec.pop("kind") == entry["kind"] == preset["kind"]
        assert preset["body"] == spec
        assert preset["endpoint"] == ROUTES[entry["kind"]]
        assert {k: preset[k] for k in ("title", "description", "file")} == {
            k: entry[k] for k in ("title", "description", "file")}


def test_every_example_file_is_a_preset() -> None:
    files = {p.name for p in EXAMPLES.glob("*.json")} - {"presets.json"}
    assert files == {e["file"] for e in INDEX}


def test_one_preset_and_an_unknown_one(client: httpx.Client) -> None:
    listed = client.get("/api/presets").json()
    r = client.get(f"/api/presets/{listed[1]['id']}")
    assert r.status_code == 200 and r.json() == listed[1]
    r = client.get("/api/presets/no-such-preset")
    assert r.status_code == 404
    assert "no-such-preset" in r.json()["detail"]


def _run(client: httpx.Client, preset_id: str) -> dict[str, Any]:
    preset = client.get(f"/api/presets/{preset_id}").json()
    r = client.post(preset["endpoint"], json=preset["body"])
    if preset_id in REFUSED:
        return {"status_code": r.status_code, **r.json()}
    assert r.status_code in (200, 201, 202), r.text
    doc: dict[str, Any] = r.json()
    if preset["kind"] == "session":
        doc = wait_until_done(client, doc["id"], seconds=300)
    return doc


@pytest.mark.parametrize("preset_id", [
    pytest.param(e["id"], marks=[pytest.mark.slow] if e["id"] in SLOW else [])
    for e in INDEX])
def test_the_preset_keeps_its_promise(client: httpx.Client, preset_id: str) -> None:
    PROMISES[preset_id](_run(client, preset_id))


@pytest.mark.slow  # a CLI process per file
@pytest.mark.parametrize("name", sorted(e["file"] for e in INDEX if e["id"] not in REFUSED))
def test_every_example_runs_with_pidlab_run(name: str, tmp_path: Path) -> None:
    backend = str(REPO / "backend")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (backend, os.environ.get("PYTHONPATH")) if p)}
    out = tmp_path / "out.json"
    proc = subprocess.run([sys.executable, "-m", "pidlab", "run", str(EXAMPLES / name),
                           "--out", str(out)], env=env, capture_output=True, timeout=300,
                          check=False)
    assert proc.returncode == 0, proc.stderr.decode()
    assert isinstance(json.loads(out.read_text()), dict)
