"""The gains the engine records at an episode frame's samples (the paced stream's step gains).

Checked against a plain numpy, one-sample-at-a-time reading of the update law (eqs. 27, 29,
31, written out again here from bench/learning.py's reference, now keeping the gains at the
samples the frame shows), and for what recording must not do: change any number.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.learning import FRAME_POINTS, SAMPLE_GAIN_EPISODES, SAMPLE_GAINS
from pidlab.core.simulate import Episode

from .reference import (
    CAT_A,
    CAT_B,
    CAT_C,
    CAT_DT,
    J_EQ33,
    PAPER_WAVE,
    W_D_EQ39,
    W_P_EQ39,
    wave_body,
    zoh_expm,
)


def numpy_session_gains(episodes: int, kept: np.ndarray, *, duration: float, control_start: float,
                        w_i: np.ndarray) -> tuple[list[float], list[np.ndarray]]:
    """Episode costs and, per episode, (3, len(kept), 2, 2): K_P, K_I, K_D at the samples
    ``kept``, each after that sample's update (the gains its control law used).

    The catamaran from zero state, reference 0, the paper wave (docs/paper.md §7), Ĵ of
    eq. 33, W_P and W_D of eq. 39, η = 1, PID gains from zero.
    """
    w_p, w_d = np.array(W_P_EQ39), np.array(W_D_EQ39)
    phi, gamma = zoh_expm(CAT_A, CAT_B, CAT_DT)
    n = int(round(duration / CAT_DT)) + 1
    t = np.arange(n) * CAT_DT
    amp, freq, phase = np.array(PAPER_WAVE["amplitude"]), PAPER_WAVE["frequency"], PAPER_WAVE["phase"]
    w = amp * np.sin(2 * np.pi * freq * t[:, None] + np.array(phase))
    k_on = int(round(control_start / CAT_DT))
    jt = J_EQ33.T
    kp, ki, kd = np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2))
    costs, recorded = [], []
    keep = set(int(k) for k in kept)
    for _ in range(episodes):
        x = np.zeros(4)
        e_prev = ei_prev = ed_prev = np.zeros(2)
        cost = 0.0
        rows = []
        for k in range(n):
            e = -(CAT_C @ x)
            if k >= k_on:
                ei = (ei_prev if k > k_on else np.zeros(2)) + e * CAT_DT
                ed = (e - e_prev) / CAT_DT
                if k > k_on:
                    cost += 0.5 * (e @ (w_p * e) + ei @ (w_i * ei) + ed @ (w_d * ed))
                    kp = kp + np.outer(jt @ (w_p * e), e_prev)
                    ki = ki + np.outer(jt @ (w_i * ei), ei_prev)
                    kd = kd + np.outer(jt @ (w_d * ed), ed_prev)
                u = kp @ e + ki @ ei + kd @ ed
            else:
                ei, ed = np.zeros(2), (e - e_prev) / CAT_DT if k else np.zeros(2)
                u = np.zeros(2)
            if k in keep:
                rows.append(np.stack([kp, ki, kd]))
            x = phi @ x + gamma @ (u + w[k])
            e_prev, ei_prev, ed_prev = e, ei, ed
        costs.append(cost)
        recorded.append(np.stack(rows, axis=1))
    return costs, recorded


CASES = {
    # 1501 samples: the frame keeps 300 of them, unevenly spaced (linspace, rounded)
    "paper, decimated": {"duration": 15.0, "control_start": 5.0, "w_i": [0.0, 0.0]},
    # with an integral weight, so K_I moves too
    "integral weight": {"duration": 15.0, "control_start": 5.0, "w_i": [50.0, 2000.0]},
    # 251 samples: every one is kept
    "short, all kept": {"duration": 2.5, "control_start": 1.0, "w_i": [50.0, 2000.0]},
}


@pytest.mark.parametrize("case", list(CASES))
def test_recorded_gains_equal_the_numpy_reference_at_the_frames_samples(case):
    spec = CASES[case]
    episodes = 3
    body = {
        "plant": "catamaran",
        "scenario": {"duration": spec["duration"], "control_start": spec["control_start"],
                     "disturbance": PAPER_WAVE},
        "weights": {"W_P": W_P_EQ39, "W_I": spec["w_i"], "W_D": W_D_EQ39},
        "eta": 1.0, "jacobian": J_EQ33.tolist(), "max_episodes": episodes,
    }
    records = list(jobs.prepare_session(body, sample_gains=True))
    assert len(records) == episodes
    frames = [r.to_frame() for r in records]
    # the kept samples, read off the frame's own times (not from the decimation helper)
    kept = np.rint(np.asarray(frames[0]["t"]) / CAT_DT).astype(int)
    n = int(round(spec["duration"] / CAT_DT)) + 1
    assert kept[0] == 0 and kept[-1] == n - 1 and len(kept) == min(n, FRAME_POINTS)
    costs, expected = numpy_session_gains(episodes, kept, duration=spec["duration"],
                                          control_start=spec["control_start"],
                                          w_i=np.array(spec["w_i"]))
    assert_allclose([r.cost for r in records], costs, rtol=1e-9)
    for record, frame, want in zip(records, frames, expected, strict=True):
        got = record.trajectory.sample_gains
        assert got is not None and got.shape == (3, len(kept), 2, 2)
        assert_allclose(got, want, rtol=1e-9, atol=1e-9)
        # the last sample is kept: its gains are the ones the episode ended with, exactly
        for i, name in enumerate(("Kp", "Ki", "Kd")):
            assert np.array_equal(got[i, -1], getattr(record.gains, name))
            # the stored frame: the same gains in single precision, one (p, q) per sample
            stored = frame[SAMPLE_GAINS][name]
            assert stored.dtype == np.float32 and stored.shape == (len(kept), 2, 2)
            assert np.array_equal(stored, got[i].astype(np.float32))
            assert_allclose(stored[-1], frame["gains"][name], rtol=1e-6)
    # the gains did move within an episode (not a comparison of constants)
    kp = expected[0][0]
    assert np.abs(kp[-1] - kp[0]).max() > 1.0
    if spec["w_i"][0]:
        assert np.abs(expected[0][1][-1]).max() > 0.01
    # before control start the gains are the ones the episode entered with
    before = np.asarray(frames[1]["t"]) < spec["control_start"]
    assert before.any()
    assert np.array_equal(records[1].trajectory.sample_gains[0][before],
                          np.broadcast_to(records[0].gains.Kp, (int(before.sum()), 2, 2)))


def _episode_pair(delayed: bool):
    run = jobs.prepare_session({"plant": "catamaran", "max_episodes": 1})
    law = run.law
    if delayed:  # the delayed-regressor loop: one tap at lag 1 and one at lag 3
        law = replace(law, taps=(np.array([1, 3]), np.stack([law.jacobian, 0.5 * law.jacobian])))
    return run, Episode(run.plant, run.scenario, run.learner.pid, law)


@pytest.mark.parametrize("delayed", [False, True], ids=["one-step", "delayed"])
@pytest.mark.parametrize("points", [FRAME_POINTS, 7, 5000])
def test_recording_changes_no_number(delayed, points):
    """With and without the recording, the same bits: outputs, inputs, cost, final gains."""
    run, episode = _episode_pair(delayed)
    gains = run.learner.pid.gains
    plain = episode.run(gains, learn=True)
    recorded = episode.run(gains, learn=True, gain_points=points)
    assert plain.sample_gains is None and recorded.sample_gains is not None
    n = plain.t.shape[0]
    assert recorded.sample_gains.shape == (3, min(n, points), 2, 2)
    assert np.array_equal(plain.y, recorded.y) and np.array_equal(plain.u, recorded.u)
    assert plain.cost == recorded.cost
    for name in ("Kp", "Ki", "Kd"):
        assert np.array_equal(getattr(plain.gains, name), getattr(recorded.gains, name))
    assert np.array_equal(recorded.sample_gains[0, -1], plain.gains.Kp)


def test_fixed_gain_runs_and_diverged_episodes_keep_no_sample_gains():
    run = jobs.prepare_session({"plant": "catamaran", "max_episodes": 1})
    fixed = Episode(run.plant, run.scenario, run.learner.pid, run.law).run(run.learner.pid.gains)
    assert fixed.sample_gains is None and fixed.gains_at(FRAME_POINTS) is None
    # the paper wave at 10° drives the loop unstable (docs/paper.md §7)
    diverging = jobs.prepare_session(wave_body(10.0), sample_gains=True)
    records = list(diverging)
    assert diverging.status == "diverged"
    assert [SAMPLE_GAINS in r.to_frame() for r in records] == [
        r.index <= SAMPLE_GAIN_EPISODES for r in records]
    _, traj = diverging.learner.diverged
    assert traj.gains_at(FRAME_POINTS) is None  # cut short: not the frame's samples
    assert SAMPLE_GAINS not in (diverging.diverged_episode() or {})
    # a frame of another resolution than the one recorded carries none either
    assert records and SAMPLE_GAINS not in records[0].to_frame(max_points=100)


def test_only_streamed_sessions_of_small_plants_keep_sample_gains():
    # A sweep point or `pidlab run` streams no steps; a plant beyond 3·p·q = 12 numbers per
    # sample would store several times its frame in gains (jobs.MAX_SAMPLE_GAINS).
    body = {"plant": "catamaran", "max_episodes": 1}
    assert SAMPLE_GAINS not in next(iter(jobs.prepare_session(body))).to_frame()
    assert SAMPLE_GAINS in next(iter(jobs.prepare_session(body, sample_gains=True))).to_frame()
    three_by_two = {"type": "state-space", "dt": 0.1, "A": [[0.5, 0.0], [0.0, 0.7]],
                    "B": [[1.0, 0.0], [0.0, 1.0]], "C": [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]}
    big = jobs.prepare_session({"plant": three_by_two, "max_episodes": 1,
                                "jacobian": [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]},
                               sample_gains=True)
    assert (big.plant.n_inputs, big.plant.n_outputs) == (2, 3)
    assert SAMPLE_GAINS not in next(iter(big)).to_frame()


def test_only_the_first_episodes_keep_sample_gains():
    body = {"plant": "catamaran", "max_episodes": SAMPLE_GAIN_EPISODES + 2,
            "scenario": {"duration": 2.0, "control_start": 0.5}}
    frames = [r.to_frame() for r in jobs.prepare_session(body, sample_gains=True)]
    assert len(frames) == SAMPLE_GAIN_EPISODES + 2
    assert [SAMPLE_GAINS in f for f in frames] == [True] * SAMPLE_GAIN_EPISODES + [False] * 2
