"""The stored episode frame's per-sample gains: cut off the episode frame, cut into the steps.

Real frames of a real (short) session; the expected texts are built by encoding the frame
dict without the gains, i.e. what an episode frame was before they were stored.
"""

from __future__ import annotations

import numpy as np
import orjson
import pytest

from pidlab.core import jobs
from pidlab.core.learning import SAMPLE_GAINS
from pidlab.encoding import dumps
from pidlab.service import pacing


@pytest.fixture(scope="module")
def frame() -> dict:
    body = {"plant": "catamaran", "max_episodes": 2,
            "scenario": {"duration": 4.0, "control_start": 1.0}}
    records = list(jobs.prepare_session(body, sample_gains=True))
    return records[-1].to_frame()


def test_the_episode_frame_is_sent_as_before(frame: dict) -> None:
    stored = dumps(frame).decode()
    assert list(frame)[-1] == SAMPLE_GAINS  # the last key: what episode_text relies on
    without = {k: v for k, v in frame.items() if k != SAMPLE_GAINS}
    assert pacing.episode_text(stored) == dumps(without).decode()
    # frames without them (an old database's, the end frame) pass unchanged
    old = dumps(without).decode()
    assert pacing.episode_text(old) == old
    end = dumps({"type": "end", "status": "stopped", "reason": None}).decode()
    assert pacing.episode_text(end) == end


def test_step_frames_cut_the_gains_like_the_samples(frame: dict) -> None:
    traj = orjson.loads(dumps(frame))
    n = len(traj["t"])
    e = pacing.errors(traj["y"], [0.0, 0.0])
    ranges = pacing.chunks(n, 0.5)
    steps = [orjson.loads(pacing.step_frame(2, traj, e, a, b, n)) for a, b in ranges]
    assert len(steps) > 1
    for name in ("Kp", "Ki", "Kd"):
        joined = [m for s in steps for m in s["gains"][name]]
        assert np.array_equal(np.array(joined, dtype=np.float32), frame[SAMPLE_GAINS][name])
        assert all(len(s["gains"][name]) == len(s["t"]) for s in steps)
    # without stored gains (or with gains of another length) a step has none
    old = {k: v for k, v in traj.items() if k != SAMPLE_GAINS}
    assert "gains" not in orjson.loads(pacing.step_frame(2, old, e, 0, 3, n))
    short = {**traj, SAMPLE_GAINS: {k: v[:-1] for k, v in traj[SAMPLE_GAINS].items()}}
    assert "gains" not in orjson.loads(pacing.step_frame(2, short, e, 0, 3, n))
