"""``pidlab run SPEC.json``: the same documents as the facade, progress on stderr, exit 2 on bad specs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from pidlab import cli, encoding
from pidlab.core import jobs

from .reference import J_EQ33, paper_session_body


def _pidlab(args, env, cwd, timeout=120):
    return subprocess.run([sys.executable, "-m", "pidlab", *args], env=env, cwd=cwd,
                          capture_output=True, timeout=timeout, check=False)


def _expected(document):
    """A facade result as it reads back from JSON (numpy arrays become lists)."""
    return json.loads(encoding.dumps(document))


@pytest.mark.slow
def test_probe_spec_prints_the_probe_result(repo, cli_env):
    proc = _pidlab(["run", "examples/paper-probe.json"], cli_env, repo)
    assert proc.returncode == 0, proc.stderr.decode()
    spec = json.loads((repo / "examples" / "paper-probe.json").read_text())
    body = {k: v for k, v in spec.items() if k != "kind"}
    assert json.loads(proc.stdout) == _expected(jobs.run_probe(body))


@pytest.mark.slow
def test_out_writes_the_result_to_a_file(repo, cli_env, tmp_path):
    out = tmp_path / "result.json"
    proc = _pidlab(["run", str(repo / "examples" / "paper-probe.json"), "--out", str(out)],
                   cli_env, tmp_path)
    assert proc.returncode == 0, proc.stderr.decode()
    assert proc.stdout == b""
    result = json.loads(out.read_bytes())
    assert result == _expected(jobs.run_probe({"plant": "catamaran", "u0": [10, 10],
                                               "delta_u": [20, 30], "settle_time": 4.0,
                                               "spacing": 3.0}))


@pytest.mark.slow
def test_session_spec_prints_one_progress_line_per_episode(cli_env, tmp_path):
    spec = tmp_path / "session.json"
    spec.write_bytes(encoding.dumps({"kind": "session", **paper_session_body(max_episodes=4)}))
    proc = _pidlab(["run", str(spec)], cli_env, tmp_path)
    assert proc.returncode == 0, proc.stderr.decode()
    lines = proc.stderr.decode().splitlines()
    episode_lines = [line for line in lines if line.startswith("episode ")]
    assert [line.split()[1] for line in episode_lines] == ["1/4", "2/4", "3/4", "4/4"]
    assert lines[-1].startswith("max_episodes:")
    doc = json.loads(proc.stdout)
    assert doc["status"] == "max_episodes"
    assert [e["index"] for e in doc["episodes"]] == [1, 2, 3, 4]
    # Same numbers as the facade gives for the same body.
    records = list(jobs.prepare_session(paper_session_body(max_episodes=4)))
    assert [e["cost"] for e in doc["episodes"]] == [r.cost for r in records]
    assert doc["comparison"] is not None and set(doc["comparison"]) >= {"pid", "baseline"}


@pytest.mark.slow
def test_ten_degree_example_ends_diverged(repo, cli_env):
    proc = _pidlab(["run", "examples/paper-wave-10deg-diverges.json"], cli_env, repo)
    assert proc.returncode == 0, proc.stderr.decode()
    doc = json.loads(proc.stdout)
    assert doc["status"] == "diverged"
    assert "went unstable in episode" in doc["reason"]
    assert proc.stderr.decode().splitlines()[-1].startswith("diverged:")


def test_bad_json_exits_2(tmp_path, capsys):
    spec = tmp_path / "bad.json"
    spec.write_text('{"kind": "probe", "plant": "catamaran",')
    assert cli.main(["run", str(spec)]) == 2
    captured = capsys.readouterr()
    assert "not valid JSON" in captured.err
    assert captured.out == ""


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"kind": "simulation", "plant": "catamaran", "scenario": {"x0": [1, 2]}}, "scenario.x0"),
        ({"kind": "session", "plant": "catamaran", "eta": -1}, "eta"),
        ({"kind": "probe", "plant": "catamaran", "delta_u": [20, 0]}, "delta_u[1]"),
        ({"kind": "session", "plant": "catamaran", "jacobian": J_EQ33.tolist(),
          "weights": {"W_P": [-1, 1]}}, "weights.W_P[0]"),
        ({"kind": "experiment", "plant": "catamaran"}, "kind"),
        ({"kind": "simulation", "plant": "submarine"}, "plant"),
        ({"kind": "probe", "plant": "catamaran", "settle_time": "soon"}, "settle_time"),
    ],
)
def test_bad_field_exits_2_naming_it(tmp_path, capsys, spec, field):
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    assert cli.main(["run", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith(f"pidlab run: {field}")


def test_missing_file_exits_2(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path / "nope.json")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_spec_that_is_not_an_object_exits_2(tmp_path, capsys):
    path = tmp_path / "spec.json"
    path.write_text("[1, 2]")
    assert cli.main(["run", str(path)]) == 2
    assert "JSON object" in capsys.readouterr().err


def test_run_spec_simulation_equals_the_facade():
    spec = json.loads(json.dumps({"kind": "simulation", "plant": "catamaran",
                                  "controller": {"type": "none"}}))
    assert _expected(cli.run_spec(spec)) == _expected(jobs.run_simulation(
        {"plant": "catamaran", "controller": {"type": "none"}}))
