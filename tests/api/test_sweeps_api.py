"""``/api/sweeps`` and ``/api/robustness`` on a real server whose jobs run on a real Dask cluster."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from websockets.sync.client import connect

from pidlab.core import jobs

from .dask_support import DaskProcesses
from .support import LiveServer, deadline_loop

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]
JAC = [[8.3e-5, 6.3e-5], [-2.9e-4, 3.69e-4]]


def base(episodes: int = 10) -> dict[str, Any]:
    body = json.loads((REPO / "examples" / "paper-learning.json").read_text())
    body.pop("kind")
    body["max_episodes"] = episodes
    return body


@pytest.fixture
def live(serve: Callable[..., LiveServer], dask_cluster: DaskProcesses,
         monkeypatch: pytest.MonkeyPatch) -> LiveServer:
    monkeypatch.setenv("PIDLAB_DASK_SCHEDULER", dask_cluster.address)
    monkeypatch.setenv("PIDLAB_MAX_SWEEP_POINTS", "40")
    return serve()


def wait_done(client: Any, path: str) -> dict[str, Any]:
    doc: dict[str, Any] = {}
    for _ in deadline_loop(120, 0.05):
        doc = client.get(path).json()
        if doc["status"] not in ("queued", "running"):
            return doc
    raise AssertionError(f"{path} still {doc.get('status')}")


@pytest.mark.parametrize(("axes", "loc"), [
    ([{"path": "eta", "values": [1.0]}, {"path": "nope", "values": [1.0]}], ["body", "axes", 1, "path"]),
    ([{"path": "eta", "values": [1.0]}, {"path": "scenario", "values": [1.0]}], ["body", "axes", 1, "path"]),
    ([{"path": "eta", "values": []}], ["body", "axes", 0, "values"]),
    ([{"path": "eta", "linspace": [0.1, 1, 200]}, {"path": "weights.W_P.0", "linspace": [1, 2, 200]}],
     ["body", "axes"]),
    ([{"path": "eta", "values": [1.0, -1.0]}], ["body", "axes", 0, "values", 1]),
])
def test_bad_axes_are_422_naming_the_axis(live: LiveServer, axes: list[Any], loc: list[Any]) -> None:
    r = live.client().post("/api/sweeps", json={"base": base(), "axes": axes})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == loc


def test_non_finite_axis_value_is_422(live: LiveServer) -> None:
    raw = ('{"base": {"plant": "catamaran"}, "axes": [{"path": "eta", "values": [1.0, NaN]}]}')
    r = live.client().post("/api/sweeps", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][:3] == ["body", "axes", 0]


def assert_parquet_is_the_csv(client: Any, path: str, csv_text: str) -> None:
    """The Parquet export (pyarrow reads it back) holds the CSV's columns and values."""
    pq = pytest.importorskip("pyarrow.parquet")
    r = client.get(path, params={"format": "parquet"})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/vnd.apache.parquet")
    table = pq.read_table(io.BytesIO(r.content)).to_pylist()
    rows = list(csv.DictReader(io.StringIO(csv_text)))
    assert len(table) == len(rows) and list(table[0]) == list(rows[0])
    for got, want in zip(table, rows, strict=True):
        for col, text in want.items():
            value = got[col]
            if text == "":
                assert value is None, col
            elif isinstance(value, bool):
                assert str(value) == text, col
            elif isinstance(value, float):
                assert value == float(text), col  # repr in the CSV: the same double
            else:
                assert str(value) == text, col


def test_sweep_runs_streams_exports_and_matches_sessions(live: LiveServer) -> None:
    c = live.client()
    spec = {"base": base(), "axes": [{"path": "eta", "values": [0.5, 2.0]},
                                     {"path": "weights.W_P.1", "values": [1000.0, 5000.0, 20000.0]}]}
    r = c.post("/api/sweeps", json=spec)
    assert r.status_code == 202, r.text
    sweep_id = r.json()["id"]
    assert r.json()["n_units"] == 6
    with connect(f"{live.ws}/api/sweeps/{sweep_id}/stream") as ws:
        frames = []
        while True:
            frame = json.loads(ws.recv(timeout=120))
            frames.append(frame)
            if frame["type"] == "end":
                break
    assert [f["type"] for f in frames] == ["point"] * 6 + ["end"]
    assert frames[-1]["status"] == "finished"
    doc = wait_done(c, f"/api/sweeps/{sweep_id}")
    assert doc["done"] == 6 and doc["mine"] is True
    assert sorted(f["index"] for f in frames[:-1]) == [r["index"] for r in doc["rows"]]
    row = doc["rows"][4]  # eta 2.0, W_P[1] 5000
    assert row["coords"] == [2.0, 5000.0]
    one = jobs.prepare_session({**base(), "eta": 2.0,
                                "weights": {**base()["weights"], "W_P": [100, 5000.0]}})
    n = sum(1 for _ in one)
    out = one.outcome()
    assert row["episodes"] == n and row["best_cost"] == out["best_cost"]
    assert row["gains"]["Kp"] == out["gains"]["Kp"]
    text = c.get(f"/api/sweeps/{sweep_id}/export", params={"format": "csv"})
    assert text.status_code == 200
    table = list(csv.DictReader(io.StringIO(text.text)))
    assert len(table) == 6
    assert float(table[4]["best_cost"]) == out["best_cost"]
    assert float(table[4]["eta"]) == 2.0 and table[4]["iae[heave]"]
    assert_parquet_is_the_csv(c, f"/api/sweeps/{sweep_id}/export", text.text)
    other = live.client()
    assert other.delete(f"/api/sweeps/{sweep_id}").status_code == 403
    assert c.delete(f"/api/sweeps/{sweep_id}").status_code == 204
    assert c.get(f"/api/sweeps/{sweep_id}").status_code == 404


def test_per_owner_limit_is_in_grid_points(live: LiveServer) -> None:
    c = live.client()
    spec = {"base": base(52), "axes": [{"path": "eta", "logspace": [0.1, 1, 30]}]}
    first = c.post("/api/sweeps", json=spec)
    assert first.status_code == 202
    second = c.post("/api/sweeps", json=spec)  # 30 + 30 > 40 points outstanding
    assert second.status_code == 429 and "grid points" in second.json()["detail"]
    assert live.client().post("/api/sweeps", json={**spec, "axes": [
        {"path": "eta", "values": [1.0]}]}).status_code == 202  # someone else is not held up
    stopped = c.post(f"/api/sweeps/{first.json()['id']}/stop")
    assert stopped.status_code == 200 and stopped.json()["status"] in ("stopped", "finished")


def test_robustness_job(live: LiveServer) -> None:
    c = live.client()
    body = {"plant": "catamaran", "controllers": [{"name": "LQR", "type": "lqr"}],
            "uncertainty": {"A": 0.0, "B": 0.0}, "samples": 4}
    r = c.post("/api/robustness", json=body)
    assert r.status_code == 202, r.text
    doc = wait_done(c, f"/api/robustness/{r.json()['id']}")
    nominal = jobs.run_simulation({"plant": "catamaran", "controller": {"type": "lqr"}})
    assert doc["status"] == "finished" and len(doc["rows"]) == 4
    assert all(row["iae"] == nominal["metrics"]["iae"] for row in doc["rows"])
    assert doc["summary"][0]["fraction_stable"] == 1.0
    assert all(row["disk_margin_input"] == doc["rows"][0]["disk_margin_input"] > 0
               for row in doc["rows"])
    text = c.get(f"/api/robustness/{r.json()['id']}/export").text
    assert_parquet_is_the_csv(c, f"/api/robustness/{r.json()['id']}/export", text)


@pytest.mark.parametrize(("body", "loc"), [
    ({"uncertainty": {"delay": 1.5}}, ["body", "uncertainty", "delay"]),
    ({"uncertainty": {"delay": -1}}, ["body", "uncertainty", "delay"]),
    ({"uncertainty": {"A": -0.1}}, ["body", "uncertainty", "A"]),
    ({"uncertainty": {"A": "big"}}, ["body", "uncertainty", "A"]),
    ({"uncertainty": {"C": 0.1}}, ["body", "uncertainty", "C"]),
    ({"uncertainty": {"params": {"k1": 0.1}}}, ["body", "uncertainty", "params", "k1"]),
    ({"plant": "quadruple-tank", "uncertainty": {"params": {"k9": 0.1}}},
     ["body", "uncertainty", "params", "k9"]),
    ({"plant": "quadruple-tank", "uncertainty": {"params": {"k1": -1}}},
     ["body", "uncertainty", "params", "k1"]),
    ({"plant": "quadruple-tank", "uncertainty": {"B": 0.1}}, ["body", "uncertainty", "B"]),
    ({"plant": "quadruple-tank", "uncertainty": {"delay": 1}}, ["body", "uncertainty", "delay"]),
    ({"samples": 0}, ["body", "samples"]),
])
def test_bad_uncertainty_is_422_naming_the_field(live: LiveServer, body: dict[str, Any],
                                                 loc: list[Any]) -> None:
    spec = {"plant": "catamaran", "controllers": [{"name": "P", "type": "pid",
                                                   "Kp": [[1.0, 0.0], [0.0, 1.0]]}], **body}
    r = live.client().post("/api/robustness", json=spec)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == loc


def test_robustness_with_delay_and_parameters(live: LiveServer) -> None:
    c = live.client()
    delayed = c.post("/api/robustness", json={
        "plant": "catamaran", "controllers": [{"name": "LQR", "type": "lqr"}],
        "uncertainty": {"delay": 1}, "samples": 6, "seed": 2})
    tank = c.post("/api/robustness", json={
        "plant": "quadruple-tank", "samples": 3, "seed": 1,
        "controllers": [{"name": "PI", "type": "pid", "Kp": [[3.0, 0.0], [0.0, 2.7]],
                         "Ki": [[0.1, 0.0], [0.0, 0.09]]}],
        "uncertainty": {"params": {"k1": 0.05, "gamma1": 0.02}}})
    assert delayed.status_code == tank.status_code == 202, (delayed.text, tank.text)
    doc = wait_done(c, f"/api/robustness/{delayed.json()['id']}")
    assert doc["request"]["uncertainty"] == {"A": 0.0, "B": 0.0, "delay": 1}
    assert {row["delay"] for row in doc["rows"]} <= {0, 1}
    assert "delay" in c.get(f"/api/robustness/{delayed.json()['id']}/export").text.splitlines()[0]
    doc = wait_done(c, f"/api/robustness/{tank.json()['id']}")
    assert doc["status"] == "finished" and len(doc["rows"]) == 3
    assert all(set(row["params"]) == {"k1", "gamma1"} for row in doc["rows"])
    header = c.get(f"/api/robustness/{tank.json()['id']}/export").text.splitlines()[0]
    assert header.endswith("params[gamma1],params[k1]")


def test_finished_jobs_outlive_a_restart(tmp_path: Path, dask_cluster: DaskProcesses,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """A finished sweep and study are in the SQLite store: after a restart on the same data
    directory GET, export and the stream give the same, and the owner can delete them."""
    from pidlab.service.settings import Settings

    from .support import ThreadServer

    monkeypatch.setenv("PIDLAB_DASK_SCHEDULER", dask_cluster.address)
    settings = Settings(data_dir=tmp_path / "data", rate=1e6)
    first = ThreadServer(settings)
    live = first.start()
    c = live.client()
    r = c.post("/api/sweeps", json={"base": base(4), "axes": [{"path": "eta", "values": [0.5, 2.0]}]})
    s = c.post("/api/robustness", json={"plant": "catamaran", "samples": 2,
                                        "controllers": [{"name": "LQR", "type": "lqr"}]})
    assert r.status_code == s.status_code == 202
    sweep_id, study_id = r.json()["id"], s.json()["id"]
    before = {p: wait_done(c, p) for p in (f"/api/sweeps/{sweep_id}", f"/api/robustness/{study_id}")}
    csv_before = c.get(f"/api/sweeps/{sweep_id}/export").text
    cookies = dict(c.cookies)
    live.close_clients()
    first.stop()

    second = ThreadServer(settings)
    live = second.start()
    try:
        c = live.client()
        c.cookies.update(cookies)  # the same person (identities are signed with the stored key)
        for path, doc in before.items():
            again = c.get(path)
            assert again.status_code == 200
            assert again.json() == doc
        assert c.get(f"/api/sweeps/{sweep_id}/export").text == csv_before
        with connect(f"{live.ws}/api/sweeps/{sweep_id}/stream") as ws:
            frames = [json.loads(ws.recv(timeout=30)) for _ in range(3)]
        assert [f["type"] for f in frames] == ["point", "point", "end"]
        assert [{k: v for k, v in f.items() if k != "type"} for f in frames[:2]] == \
            before[f"/api/sweeps/{sweep_id}"]["rows"]
        assert live.client().delete(f"/api/sweeps/{sweep_id}").status_code == 403  # not theirs
        assert c.delete(f"/api/sweeps/{sweep_id}").status_code == 204
        assert c.get(f"/api/sweeps/{sweep_id}").status_code == 404
        assert c.get(f"/api/robustness/{study_id}").status_code == 200
    finally:
        live.close_clients()
        second.stop()
