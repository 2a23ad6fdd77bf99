"""The token bucket, the credentials and the settings, without a server (the hub: tests/service)."""

from __future__ import annotations

import base64
import hashlib
import hmac

import pytest

from pidlab.service.identity import ACCESS_COOKIE, IDS_KEPT, INSTRUCTOR_COOKIE, Credentials
from pidlab.service.limits import LimitExceeded, RateLimiter
from pidlab.service.settings import Settings, default_data_dir


def test_token_bucket() -> None:
    now = [0.0]
    limiter = RateLimiter(rate=2.0, capacity=3.0, clock=lambda: now[0])
    assert [limiter.acquire("a") for _ in range(3)] == [0.0, 0.0, 0.0]
    assert limiter.acquire("a") == pytest.approx(0.5)
    assert limiter.acquire("b") == 0.0  # buckets are per key
    now[0] = 1.0  # two tokens back
    assert [limiter.acquire("a") for _ in range(2)] == [0.0, 0.0]
    assert limiter.acquire("a") > 0
    assert LimitExceeded("x", 0.2).retry_after == 1
    assert LimitExceeded("x", 2.5).retry_after == 3


def test_bucket_memory_is_bounded() -> None:
    limiter = RateLimiter(rate=1.0, capacity=1.0, max_keys=10)
    for i in range(100):
        limiter.acquire(str(i))
    assert len(limiter._buckets) == 10


def test_identity_cookies_are_signed() -> None:
    creds = Credentials(b"k" * 32, None, None)
    ident, cookie = creds.new_identity()
    assert creds.parse_identity(cookie) == ident
    assert creds.parse_identity(ident + ".forged") is None
    assert creds.parse_identity("x") is None and creds.parse_identity(None) is None
    other = Credentials(b"j" * 32, None, None)
    assert other.parse_identity(cookie) is None
    assert creds.label(ident).startswith("guest-") and ident not in creds.label(ident)
    assert creds.is_authorized({}, None)  # no access code: open
    assert not creds.is_instructor({}, None)  # and nobody is instructor


def test_kept_signatures_and_labels_are_the_hmacs_and_bounded() -> None:
    """Signatures and labels of recently seen ids are kept, not trusted: a forged cookie
    for a kept id is still refused, and each kept value is the HMAC made afresh."""
    secret = b"k" * 32
    creds = Credentials(secret, None, None)
    ident, cookie = creds.new_identity()
    for _ in range(3):
        assert creds.parse_identity(cookie) == ident
        assert creds.parse_identity(ident + "." + cookie.split(".")[1][::-1]) is None
    mac = hmac.new(secret, b"id:" + ident.encode(), hashlib.sha256).digest()[:16]
    assert cookie == f"{ident}.{base64.urlsafe_b64encode(mac).decode().rstrip('=')}"
    label = hmac.new(secret, b"label:" + ident.encode(), hashlib.sha256).hexdigest()[:6]
    assert creds.label(ident) == creds.label(ident) == f"guest-{label}"
    for i in range(IDS_KEPT + 100):  # a student rotating forged ids
        creds.parse_identity(f"{'x' * 20}{i}.forged")
    info = creds._sign.cache_info()  # type: ignore[attr-defined]
    assert info.currsize == IDS_KEPT
    assert creds.parse_identity(cookie) == ident  # made again once pushed out


def test_access_and_instructor_codes() -> None:
    creds = Credentials(b"k" * 32, "letmein", "teach")
    assert creds.access_required and creds.instructor_enabled
    assert creds.check_code("wrong", "student") is None
    token = creds.check_code("letmein", "student")
    assert token is not None and "letmein" not in token
    assert creds.is_authorized({ACCESS_COOKIE: token}, None)
    assert not creds.is_authorized({ACCESS_COOKIE: token + "x"}, None)
    assert creds.is_authorized({}, "letmein") and not creds.is_authorized({}, "nope")
    assert creds.check_code("letmein", "instructor") is None
    itok = creds.check_code("teach", "instructor")
    assert itok is not None
    assert creds.is_instructor({INSTRUCTOR_COOKIE: itok}, None)
    assert creds.is_authorized({INSTRUCTOR_COOKIE: itok}, None)
    assert not creds.is_instructor({ACCESS_COOKIE: token}, None)
    no_fallback = Credentials(b"k" * 32, "letmein", None)  # no instructor code: no instructor
    assert no_fallback.check_code("letmein", "instructor") is None
    assert not no_fallback.is_instructor({}, "letmein")


def test_settings_from_env(tmp_path) -> None:  # type: ignore[no-untyped-def]
    s = Settings.from_env({
        "PIDLAB_DATA_DIR": str(tmp_path), "PIDLAB_MAX_RUNNING": "4", "PIDLAB_RATE": "5",
        "PIDLAB_ALLOWED_ORIGINS": "https://a.example/, http://b.example:8080",
        "PIDLAB_ACCESS_CODE": "secret-code", "PIDLAB_INSTRUCTOR_CODE": "",
    })
    assert s.data_dir == tmp_path and s.max_running == 4 and s.rate == 5.0
    assert s.bucket_size == 15.0
    assert s.allowed_origins == ("https://a.example", "http://b.example:8080")
    assert s.access_code == "secret-code" and s.instructor_code is None
    assert "secret-code" not in repr(s)
    defaults = Settings.from_env({"XDG_DATA_HOME": str(tmp_path / "xdg")})
    assert defaults.data_dir == tmp_path / "xdg" / "pidlab"
    assert (defaults.max_running, defaults.max_queued, defaults.max_per_user) == (2, 100, 3)
    assert default_data_dir({}).parts[-3:] == (".local", "share", "pidlab")
    with pytest.raises(ValueError, match="PIDLAB_MAX_RUNNING"):
        Settings.from_env({"PIDLAB_MAX_RUNNING": "two"})
    with pytest.raises(ValueError, match="PIDLAB_RATE"):
        Settings.from_env({"PIDLAB_RATE": "nan"})


@pytest.mark.parametrize("freeze", [True, False])
def test_the_served_app_freezes_what_its_warm_up_loaded(freeze: bool) -> None:
    """``pidlab serve``'s warm-up ends with ``gc.freeze()`` (in a fresh interpreter: a test
    process must not freeze its own objects); an app made for another process does not."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    backend = str(Path(__file__).resolve().parents[2] / "backend")
    code = (f"import gc; from pidlab.api import main; main._warm_up({freeze!r}); "
            "print(gc.get_freeze_count())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": backend}, timeout=300, check=True)
    count = int(out.stdout.split()[-1])
    assert (count > 10_000) if freeze else count == 0
