"""``pidlab.client`` drives a real server through every call, sync and async."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pidlab.client import AsyncClient, Client, EndFrame, EpisodeFrame, PidlabClientError, PointFrame
from pidlab.core import jobs

from .dask_support import DaskProcesses
from .support import LiveServer

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]


def example(name: str) -> dict[str, Any]:
    body = json.loads((REPO / "examples" / name).read_text())
    body.pop("kind")
    return body


@pytest.fixture
def live(serve: Callable[..., LiveServer], dask_cluster: DaskProcesses,
         monkeypatch: pytest.MonkeyPatch) -> LiveServer:
    monkeypatch.setenv("PIDLAB_DASK_SCHEDULER", dask_cluster.address)
    return serve(access_code="lab-code")


def records(table: Any) -> list[dict[str, Any]]:
    return table.to_dict("records") if hasattr(table, "to_dict") else table


def test_every_call(live: LiveServer) -> None:
    with Client(live.url) as stranger, pytest.raises(PidlabClientError) as info:
        stranger.probe(example("paper-probe.json"))
    assert info.value.status == 401
    with Client(live.url, access_code="lab-code") as lab:
        probe = lab.probe(example("paper-probe.json"))
        ref = jobs.run_probe(example("paper-probe.json"))
        assert probe["jacobian"] == np.asarray(ref["jacobian"]).tolist()
        sim = lab.simulate(example("paper-lqr.json"))
        assert sim["metrics"]["iae"] == jobs.run_simulation(example("paper-lqr.json"))["metrics"]["iae"]

        body = {**example("paper-learning.json"), "max_episodes": 12}
        run = lab.session(body)
        frames = list(run.stream())
        assert all(isinstance(f, EpisodeFrame) for f in frames[:-1])
        assert isinstance(frames[-1], EndFrame)
        doc = run.result()
        assert [f.index for f in frames[:-1]] == [e["index"] for e in doc["episodes"]]
        assert [f.cost for f in frames[:-1]] == [e["cost"] for e in doc["episodes"]]

        with pytest.raises(PidlabClientError) as info:
            lab.sweep({"base": body, "axes": [{"path": "eta", "values": [1.0]},
                                              {"path": "weights.W_X.0", "values": [1.0]}]})
        assert info.value.status == 422
        assert info.value.locations == [("body", "axes", 1, "path")]

        table = records(lab.sweep({"base": body, "axes": [
            {"path": "eta", "values": [0.5, 2.0]}, {"path": "weights.W_P.1", "values": [1e3, 1e4]}]}))
        assert [r["index"] for r in table] == [0, 1, 2, 3]
        assert [(r["eta"], r["weights.W_P.1"]) for r in table] == [(0.5, 1e3), (0.5, 1e4),
                                                                    (2.0, 1e3), (2.0, 1e4)]
        one = jobs.prepare_session({**body, "eta": 2.0,
                                    "weights": {**body["weights"], "W_P": [100, 1e4]}})
        for _ in one:
            pass
        out = one.outcome()
        assert table[3]["best_cost"] == out["best_cost"]
        assert table[3]["Kp[0][1]"] == np.asarray(out["gains"]["Kp"])[0, 1]
        assert table[3]["iae[pitch]"] == out["comparison"]["pid"]["iae"][1]

        job = lab.sweep_job({"base": body, "axes": [{"path": "eta", "values": [0.5, 1.0, 2.0]}]})
        points = list(job.stream())
        assert [type(f) for f in points] == [PointFrame] * 3 + [EndFrame]
        assert b"best_cost" in job.export("csv").splitlines()[0]
        job.delete()

        rob = records(lab.robustness({"plant": "catamaran", "samples": 3, "seed": 1,
                                      "uncertainty": {"A": 0.1, "B": 0.1},
                                      "controllers": [{"name": "LQR", "type": "lqr"}]}))
        assert [r["sample"] for r in rob] == [0, 1, 2]
        assert all(r["controller"] == "LQR" and r["spectral_radius"] is not None for r in rob)


def test_async_client(live: LiveServer) -> None:
    async def main() -> None:
        async with AsyncClient(live.url, access_code="lab-code") as lab:
            probe = await lab.probe(example("paper-probe.json"))
            ref = jobs.run_probe(example("paper-probe.json"))
            assert probe["jacobian"] == np.asarray(ref["jacobian"]).tolist()
            sim = await lab.simulate(example("paper-lqr.json"))
            assert sim["status"] == "ok"
            run = await lab.session({**example("paper-learning.json"), "max_episodes": 5})
            frames = [f async for f in run.stream()]
            assert isinstance(frames[-1], EndFrame) and len(frames) == 6
            assert (await run.result())["status"] == "max_episodes"
            table = records(await lab.sweep({"base": {**example("paper-learning.json"),
                                                      "max_episodes": 5},
                                             "axes": [{"path": "eta", "values": [1.0, 2.0]}]}))
            assert [r["eta"] for r in table] == [1.0, 2.0]
            rob = records(await lab.robustness({"plant": "catamaran", "samples": 2,
                                                "controllers": [{"type": "lqr"}]}))
            assert len(rob) == 2
            with pytest.raises(PidlabClientError) as info:
                await lab.simulate({"plant": "catamaran", "controller": {"type": "pid", "Kp": [1]}})
            assert info.value.status == 422 and info.value.locations

    asyncio.run(main())
