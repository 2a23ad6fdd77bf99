"""Server settings: a frozen dataclass read from ``PIDLAB_*`` environment variables."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path


def default_data_dir(environ: Mapping[str, str] | None = None) -> Path:
    """Per-user data folder: ``$XDG_DATA_HOME/pidlab``, else ``~/.local/share/pidlab``."""
    env = os.environ if environ is None else environ
    base = env.get("XDG_DATA_HOME", "").strip()
    root = Path(base) if base else Path.home() / ".local" / "share"
    return root / "pidlab"


@dataclass(frozen=True)
class Settings:
    """Everything the server can be told, with the documented defaults.

    The two codes are kept out of ``repr`` so that logging a ``Settings`` never
    prints them.
    """

    data_dir: Path = field(default_factory=default_data_dir)
    host: str = "127.0.0.1"
    port: int = 8000
    max_running: int = 2
    max_queued: int = 100
    max_per_user: int = 3
    rate: float = 20.0
    burst: float | None = None
    allowed_origins: tuple[str, ...] = ()
    access_code: str | None = field(default=None, repr=False)
    instructor_code: str | None = field(default=None, repr=False)
    max_body_bytes: int = 1 << 20
    stream_queue_frames: int = 256
    shutdown_timeout: float = 10.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "data_dir", Path(self.data_dir).expanduser())
        for name in ("max_running", "max_per_user", "stream_queue_frames", "max_body_bytes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.max_queued < 0:
            raise ValueError(f"max_queued must be 0 or more, got {self.max_queued}")
        if not self.rate > 0:
            raise ValueError(f"rate must be a positive number of requests/s, got {self.rate}")
        if self.burst is not None and not self.burst >= 1:
            raise ValueError(f"burst must be at least 1 request, got {self.burst}")
        origins = tuple(_normalise_origin(o) for o in self.allowed_origins if o.strip())
        object.__setattr__(self, "allowed_origins", origins)
        for name in ("access_code", "instructor_code"):
            if getattr(self, name) == "":
                object.__setattr__(self, name, None)

    @property
    def bucket_size(self) -> float:
        """Token-bucket capacity: ``burst``, or three seconds' worth of ``rate``."""
        return self.burst if self.burst is not None else max(1.0, 3.0 * self.rate)

    @property
    def database_path(self) -> Path:
        """Where the SQLite database lives."""
        return self.data_dir / "pidlab.sqlite3"

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: object) -> Settings:
        """Read ``PIDLAB_*`` variables; an unset or empty variable keeps the default."""
        env = os.environ if environ is None else environ

        def get(name: str) -> str | None:
            value = env.get(f"PIDLAB_{name}", "").strip()
            return value or None

        values: dict[str, object] = {}
        if (data_dir := get("DATA_DIR")) is not None:
            values["data_dir"] = Path(data_dir)
        else:
            values["data_dir"] = default_data_dir(env)
        if (host := get("HOST")) is not None:
            values["host"] = host
        for name in ("PORT", "MAX_RUNNING", "MAX_QUEUED", "MAX_PER_USER"):
            if (raw := get(name)) is not None:
                values[name.lower()] = _parse_int(f"PIDLAB_{name}", raw)
        if (raw := get("STREAM_QUEUE")) is not None:  # tuning: frames a reader may lag
            values["stream_queue_frames"] = _parse_int("PIDLAB_STREAM_QUEUE", raw)
        for name in ("RATE", "BURST"):
            if (raw := get(name)) is not None:
                values[name.lower()] = _parse_float(f"PIDLAB_{name}", raw)
        if (origins := get("ALLOWED_ORIGINS")) is not None:
            values["allowed_origins"] = tuple(o for o in origins.split(",") if o.strip())
        values["access_code"] = get("ACCESS_CODE")
        values["instructor_code"] = get("INSTRUCTOR_CODE")
        values.update(overrides)
        return cls(**values)  # type: ignore[arg-type]


def _normalise_origin(origin: str) -> str:
    return origin.strip().rstrip("/").lower()


def _parse_int(name: str, raw: str) -> int:
    try:
        return int(raw)
    except ValueError:
        raise ValueError(f"{name} must be a whole number, got {raw!r}") from None


def _parse_float(name: str, raw: str) -> float:
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{name} must be a number, got {raw!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise ValueError(f"{name} must be a finite number, got {raw!r}")
    return value
