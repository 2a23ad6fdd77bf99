"""Settings: every PIDLAB_* variable, its default, and one clear line for a bad value."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import pidlab
from pidlab.service.settings import Settings, SettingsError

REPO = Path(__file__).resolve().parents[2]

#: variable -> (raw value, field, expected parsed value); the names the README, the
#: docs and docker/ use.
VARIABLES = {
    "PIDLAB_DATA_DIR": ("/srv/lab", "data_dir", Path("/srv/lab")),
    "PIDLAB_HOST": ("0.0.0.0", "host", "0.0.0.0"),
    "PIDLAB_PORT": ("8123", "port", 8123),
    "PIDLAB_MAX_RUNNING": ("4", "max_running", 4),
    "PIDLAB_MAX_QUEUED": ("0", "max_queued", 0),
    "PIDLAB_MAX_PER_USER": ("5", "max_per_user", 5),
    "PIDLAB_RATE": ("2.5", "rate", 2.5),
    "PIDLAB_BURST": ("7", "burst", 7.0),
    "PIDLAB_ALLOWED_ORIGINS": ("https://Lab.example/ ,http://b:1", "allowed_origins",
                               ("https://lab.example", "http://b:1")),
    "PIDLAB_ACCESS_CODE": ("class", "access_code", "class"),
    "PIDLAB_INSTRUCTOR_CODE": ("teach", "instructor_code", "teach"),
    "PIDLAB_MAX_BODY_BYTES": ("2048", "max_body_bytes", 2048),
    "PIDLAB_STREAM_QUEUE": ("64", "stream_queue_frames", 64),
    "PIDLAB_SHUTDOWN_TIMEOUT": ("3", "shutdown_timeout", 3.0),
    "PIDLAB_MAX_CONNECTIONS": ("500", "max_connections", 500),
    "PIDLAB_BACKLOG": ("128", "backlog", 128),
    "PIDLAB_KEEP_ALIVE_TIMEOUT": ("9", "keep_alive_timeout", 9),
    "PIDLAB_HEADER_TIMEOUT": ("4.5", "header_timeout", 4.5),
    "PIDLAB_BODY_TIMEOUT": ("12", "body_timeout", 12.0),
}


@pytest.mark.parametrize("name", sorted(VARIABLES))
def test_each_variable_is_read(name: str) -> None:
    raw, field, expected = VARIABLES[name]
    assert getattr(Settings.from_env({name: raw}), field) == expected


def test_defaults_and_blank_values(tmp_path: Path) -> None:
    blank = {name: "  " for name in VARIABLES} | {"XDG_DATA_HOME": str(tmp_path)}
    s = Settings.from_env(blank)  # blank is unset: every default
    assert s.data_dir == tmp_path / "pidlab"
    assert (s.host, s.port) == ("127.0.0.1", 8000)
    assert (s.max_running, s.max_queued, s.max_per_user, s.rate, s.burst) == (2, 100, 3, 20.0, None)
    assert s.bucket_size == 60.0 and s.allowed_origins == ()
    assert s.access_code is None and s.instructor_code is None
    assert (s.max_connections, s.backlog, s.keep_alive_timeout) == (2048, 2048, 5)
    assert (s.header_timeout, s.body_timeout) == (10.0, 30.0)


def test_overrides_win_and_codes_stay_out_of_repr() -> None:
    s = Settings.from_env({"PIDLAB_PORT": "9000", "PIDLAB_HOST": "0.0.0.0",
                           "PIDLAB_ACCESS_CODE": "s3cret-class"}, port=9100)
    assert (s.host, s.port) == ("0.0.0.0", 9100)
    assert "s3cret-class" not in repr(s) and "s3cret-class" not in str(s)


def test_environment_mapping_not_os_environ(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PIDLAB_PORT", "abc")
    assert Settings.from_env({}).port == 8000  # the mapping given, not the process's
    with pytest.raises(SettingsError):
        Settings.from_env()
    assert Settings.from_env({"PIDLAB_PORT": "1234"}).port == 1234


@pytest.mark.parametrize(("env", "line"), [
    ({"PIDLAB_PORT": "abc"}, "PIDLAB_PORT must be a whole number, got 'abc'"),
    ({"PIDLAB_PORT": "70000"}, "PIDLAB_PORT must be at most 65535, got '70000'"),
    ({"PIDLAB_MAX_RUNNING": "0"}, "PIDLAB_MAX_RUNNING must be at least 1, got '0'"),
    ({"PIDLAB_RATE": "nan"}, "PIDLAB_RATE must be a finite number, got 'nan'"),
    ({"PIDLAB_RATE": "-1"}, "PIDLAB_RATE must be more than 0, got '-1'"),
    ({"PIDLAB_STREAM_QUEUE": "many"}, "PIDLAB_STREAM_QUEUE must be a whole number, got 'many'"),
    ({"PIDLAB_HEADER_TIMEOUT": "inf"}, "PIDLAB_HEADER_TIMEOUT must be a finite number, got 'inf'"),
])
def test_bad_value_names_the_variable(env: dict[str, str], line: str) -> None:
    with pytest.raises(SettingsError) as info:
        Settings.from_env(env)
    assert str(info.value) == line


def test_direct_construction_validates() -> None:
    assert Settings(stream_queue_frames=8, data_dir=Path("~/x")).data_dir == Path.home() / "x"
    with pytest.raises(ValueError, match="max_running"):
        Settings(max_running=0)


def _serve(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("PIDLAB_")}
    clean["PYTHONPATH"] = str(Path(pidlab.__file__).resolve().parents[1])
    return subprocess.run([sys.executable, "-m", "pidlab", "serve", *args], env=clean | env,
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)


def test_serve_bad_variable_is_one_line_exit_2() -> None:
    done = _serve({"PIDLAB_PORT": "abc"})
    assert done.returncode == 2
    assert done.stderr.strip() == "pidlab serve: PIDLAB_PORT must be a whole number, got 'abc'"
    assert "Traceback" not in done.stderr


def test_serve_bad_flag_exit_2() -> None:
    done = _serve({}, "--port", "http")
    assert done.returncode == 2 and "--port" in done.stderr and "Traceback" not in done.stderr


def test_one_version_source() -> None:
    # pyproject.toml takes the version from the package (hatch dynamic version)
    text = (REPO / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in text and 'path = "backend/pidlab/__init__.py"' in text
    assert "\nversion =" not in text.split("[project]", 1)[1].split("\n[", 1)[0]
    assert pidlab.__version__.count(".") >= 2



def _names(requirements: list[str]) -> set[str]:
    return {re.split(r"[\s\[<>=!~;]", r.strip(), maxsplit=1)[0].lower().replace("_", "-")
            for r in requirements if r.strip()}


def _locked(path: Path) -> set[str]:
    return _names([line for line in path.read_text().splitlines()
                   if line and not line.startswith((" ", "#", "-"))])


def test_locks_cover_pyproject() -> None:
    # scripts/_setup.sh and the image install a lock, then pidlab with --no-deps: a
    # dependency missing from the lock would be missing from CI and from the image.
    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    runtime, test = _names(project["dependencies"]), _names(project["optional-dependencies"]["test"])
    regenerate = "stale lock: run `bash scripts/lock.sh` and commit requirements*.lock"
    assert runtime <= _locked(REPO / "requirements.lock"), regenerate
    assert runtime | test <= _locked(REPO / "requirements-test.lock"), regenerate
