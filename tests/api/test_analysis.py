"""``POST /api/analysis`` on a real server: closed-loop numbers checked against loops built here."""

from __future__ import annotations

import math
from typing import Any

import httpx
import numpy as np
import orjson
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import expm

A = np.array([[0, 1, 0, 0], [-109.21, -4.19, -5.69, -0.24], [0, 0, 0, 1],
              [-26.45, -3.54, -94.10, -6.43]])
B = np.array([[0, 0], [1.68, 1.30], [0, 0], [-5.91, 7.61]])
C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
DT = 0.01
K_EQ36 = np.array([[3.06, 4.76, -3.16, -1.68], [4.39, 3.59, 3.66, 2.42]])
KP_EQ40 = [[94.47, -128.88], [73.48, 164.43]]
KD_EQ40 = [[9.01, -11.94], [7.01, 15.23]]


def _zoh() -> tuple[np.ndarray, np.ndarray]:
    m = np.zeros((6, 6))
    m[:4, :4], m[:4, 4:] = A, B
    e = expm(m * DT)
    return e[:4, :4], e[:4, 4:]


def _post(client: httpx.Client, body: dict[str, Any]) -> httpx.Response:
    res = client.post("/api/analysis", json=body)
    orjson.loads(res.content)  # strict JSON: NaN or Infinity would not parse
    return res


def test_default_baseline_is_the_sampled_eq36_loop(client: httpx.Client) -> None:
    res = _post(client, {"plant": "catamaran"})
    assert res.status_code == 200, res.text
    doc = res.json()
    phi, gamma = _zoh()
    rho = max(abs(np.linalg.eigvals(phi - gamma @ K_EQ36)))
    assert doc["spectral_radius"] == pytest.approx(rho, rel=1e-9)
    assert doc["stable"] is True and doc["tolerance"] > 0 and "tolerance" in doc["verdict"]
    assert doc["plant"]["linearized"] is False and doc["time_unit"] == "s"
    assert doc["margins"]["input"]["disk_margin"] > 0


def test_eq40_pd_shows_the_lightly_damped_pair(client: httpx.Client) -> None:
    doc = _post(client, {"plant": "catamaran",
                         "controller": {"type": "pid", "Kp": KP_EQ40, "Kd": KD_EQ40}}).json()
    phi, gamma = _zoh()
    kp, kd = np.array(KP_EQ40), np.array(KD_EQ40)
    # state (x, y(t−1)); e = −Cx; u = Kp e + Kd (e − e(t−1))/Δt = −(Kp + Kd/Δt) C x + Kd/Δt y(t−1)
    a = np.block([[phi - gamma @ (kp + kd / DT) @ C, gamma @ kd / DT], [C, np.zeros((2, 2))]])
    z = np.linalg.eigvals(a)
    got = np.array([complex(*row["z"]) for row in doc["eigenvalues"]])
    key = lambda v: (round(v.real, 9), round(v.imag, 9))  # noqa: E731
    assert_allclose(sorted(got, key=key), sorted(z, key=key), atol=1e-9)
    fast_pair = [row for row in doc["eigenvalues"] if abs(row["s"][1]) > 100]
    assert [round(row["s"][0], 2) for row in fast_pair] == [-0.23, -0.23]
    assert doc["margins"]["output"]["disk_margin"] < 0.5  # the pair makes the loop fragile


def test_unstable_loop_has_null_margins_and_says_why(client: httpx.Client) -> None:
    doc = _post(client, {"plant": "catamaran", "controller": {
        "type": "pid", "Kp": KP_EQ40, "Kd": (1.3 * np.array(KD_EQ40)).tolist()}}).json()
    assert doc["stable"] is False and doc["spectral_radius"] > 1
    assert doc["margins"] == {"input": None, "output": None,
                              "note": "unstable loop: margins undefined"}
    assert all(math.isfinite(v) for row in doc["eigenvalues"] for v in row["z"])


def test_lqg_on_the_tank_is_labelled_a_linearisation(client: httpx.Client) -> None:
    doc = _post(client, {"plant": {"id": "quadruple-tank", "params": {"operating_point": "P+"}},
                         "controller": {"type": "lqg", "Qn": [[0.1, 0], [0, 0.1]]}}).json()
    assert doc["plant"]["linearized"] is True
    assert doc["controller"]["type"] == "lqg" and len(doc["controller"]["L"]) == 4


@pytest.mark.parametrize(("controller", "loc"), [
    ({"type": "pid", "Kp": [[1.0, 2.0, 3.0]]}, ["body", "controller", "Kp"]),
    ({"type": "lqr", "K": [[1.0, 2.0]]}, ["body", "controller", "K"]),
    ({"type": "lqg", "Rn": [[1.0]]}, ["body", "controller", "Rn"]),
    ({"type": "lqi", "Q_I": [[1.0, 0.0, 0.0]]}, ["body", "controller", "Q_I"]),
    ({"type": "lqg", "Qx": [[1.0]]}, ["body", "controller", "Qx"]),
    ({"type": "lqr", "design": "sampled"}, ["body", "controller", "design"]),
])
def test_a_loop_that_cannot_be_formed_is_422_naming_the_field(
        client: httpx.Client, controller: dict[str, Any], loc: list[str]) -> None:
    res = _post(client, {"plant": "catamaran", "controller": controller})
    assert res.status_code == 422, res.text
    assert res.json()["detail"][0]["loc"] == loc


def test_measured_boundary_beside_eq21(client: httpx.Client) -> None:
    res = client.post("/api/convergence/boundary", json={"plant": "catamaran", "eta": 10.0})
    assert res.status_code == 200, res.text
    doc = orjson.loads(res.content)
    measured, eq21 = doc["measured"], doc["convergence"]
    assert measured["inside"] is False and "outside the boundary" in measured["verdict"]
    # η = 10 diverges (issue 9: in episode 20); the boundary lies below it, above the paper's η = 1
    assert 1.0 <= measured["eta_boundary"] < 10.0
    assert measured["trials"][0] == {"eta": 10.0, "diverged": True, "episode": 20,
                                     "episodes": 19, "status": "diverged"}
    assert eq21["eta_max"] > 1e6 and "neither guarantees nor rules out" in eq21["label"]


def test_measured_boundary_refuses_a_bad_session_body(client: httpx.Client) -> None:
    res = client.post("/api/convergence/boundary", json={"plant": "catamaran", "eta": -1})
    assert res.status_code == 422 and res.json()["detail"][0]["loc"] == ["body", "eta"]


def test_a_session_can_carry_its_measured_boundary(client: httpx.Client) -> None:
    from .support import wait_until_done

    created = client.post("/api/sessions", json={"plant": "catamaran", "eta": 5.0,
                                                 "measure_boundary": True})
    assert created.status_code == 201, created.text
    doc = wait_until_done(client, created.json()["id"])
    assert doc["status"] == "diverged"  # issue 9: η = 5 diverges in episode 40
    measured = doc["convergence"]["measured"]
    assert measured["inside"] is False and measured["trials"][0]["episode"] == 40
    assert 1.0 <= measured["eta_boundary"] < 5.0
    assert doc["request"]["measure_boundary"] is True
    pid = doc["comparison"]["pid"]
    assert isinstance(pid["stable"], bool) and pid["blew_up"] is False  # the best gains, frozen
