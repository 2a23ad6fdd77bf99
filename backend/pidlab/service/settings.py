"""Server settings: one validated model read from the ``PIDLAB_*`` environment.

Every variable is ``PIDLAB_`` + the field name in capitals (``max_running`` is
``PIDLAB_MAX_RUNNING``); the one exception is ``stream_queue_frames``, read from
``PIDLAB_STREAM_QUEUE``. An unset or empty variable keeps the default. ``pidlab serve``
reads them once, lets ``--host``/``--port`` override, and hands the same object to the
app and to uvicorn (docs/api.md and docs/instructors.md list them all).
"""

from __future__ import annotations

import ipaddress
import os
from collections.abc import Collection, Mapping
from contextvars import ContextVar
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, ValidationError, field_validator
from pydantic_settings import (
    BaseSettings,
    EnvSettingsSource,
    NoDecode,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
)

ENV_PREFIX = "PIDLAB_"

#: The environment ``Settings.from_env`` reads instead of ``os.environ`` (None: os.environ).
_ENVIRON: ContextVar[Mapping[str, str] | None] = ContextVar("pidlab_settings_environ", default=None)


def default_data_dir(environ: Mapping[str, str] | None = None) -> Path:
    """Per-user data folder: ``$XDG_DATA_HOME/pidlab``, else ``~/.local/share/pidlab``."""
    env = os.environ if environ is None else environ
    base = env.get("XDG_DATA_HOME", "").strip()
    root = Path(base) if base else Path.home() / ".local" / "share"
    return root / "pidlab"


class SettingsError(ValueError):
    """A bad setting, in one line per problem naming the variable (``PIDLAB_PORT ...``)."""


class _MappingEnvSource(EnvSettingsSource):
    """The ``PIDLAB_*`` variables of an explicit mapping (``from_env``) or ``os.environ``."""

    def _load_env_vars(self) -> Mapping[str, str | None]:
        environ = _ENVIRON.get()
        environ = os.environ if environ is None else environ
        # Names are matched case-insensitively; a blank value counts as unset.
        return {k.lower(): v for k, v in environ.items() if v.strip()}


class Settings(BaseSettings):
    """Everything the server can be told, with the documented defaults.

    The two codes are kept out of ``repr`` so that logging a ``Settings`` never
    prints them.
    """

    model_config = SettingsConfigDict(
        env_prefix=ENV_PREFIX,
        env_ignore_empty=True,
        extra="ignore",  # PIDLAB_TEST_IMAGE and friends belong to the tests, not the server
        frozen=True,
        validate_by_name=True,
        str_strip_whitespace=True,
    )

    # where the server keeps its data and listens
    data_dir: Path = Field(default_factory=default_data_dir)
    host: str = Field("127.0.0.1", min_length=1)
    port: int = Field(8000, ge=1, le=65535)
    # computing sessions
    max_running: int = Field(2, ge=1)
    max_queued: int = Field(100, ge=0)
    max_per_user: int = Field(3, ge=1)
    # requests per second per student, and the bucket (default three seconds' worth)
    rate: float = Field(20.0, gt=0, allow_inf_nan=False)
    burst: float | None = Field(None, ge=1, allow_inf_nan=False)
    allowed_origins: Annotated[tuple[str, ...], NoDecode] = ()
    access_code: str | None = Field(None, repr=False)
    instructor_code: str | None = Field(None, repr=False)
    max_body_bytes: int = Field(1 << 20, ge=1)
    stream_queue_frames: int = Field(256, ge=1, validation_alias="PIDLAB_STREAM_QUEUE")
    shutdown_timeout: float = Field(10.0, ge=0, allow_inf_nan=False)
    # uvicorn: connections and timeouts (slow or half-open clients)
    max_connections: int = Field(2048, ge=1)
    backlog: int = Field(2048, ge=1, le=65535)
    keep_alive_timeout: int = Field(5, ge=1)
    header_timeout: float = Field(10.0, gt=0, allow_inf_nan=False)
    body_timeout: float = Field(30.0, gt=0, allow_inf_nan=False)
    # the gate: proxies believed, host names answered, code cookies, identities, guesses
    trusted_proxies: Annotated[tuple[str, ...], NoDecode] = ()  # addresses or networks
    allowed_hosts: Annotated[tuple[str, ...], NoDecode] = ()  # besides localhost and IPs
    access_max_age: int = Field(7 * 24 * 3600, ge=1)  # s a class-code cookie is honoured
    instructor_max_age: int = Field(12 * 3600, ge=1)  # s an instructor sign-in is honoured
    identity_rate: float = Field(0.5, gt=0, allow_inf_nan=False)  # new identities/s/address
    identity_burst: float = Field(120.0, ge=1, allow_inf_nan=False)  # ... after this many
    guess_interval: float = Field(3.0, gt=0, allow_inf_nan=False)  # s per wrong code/address
    # service limits (issue 13): work per session and per owner in states × samples ×
    # episodes (1e9 is the core's largest session), open streams per identity, the seconds
    # a stream send may take, and saved probes/simulations per owner (count, bytes)
    max_session_cost: float = Field(1e9, gt=0, allow_inf_nan=False)
    max_owner_cost: float = Field(2e9, gt=0, allow_inf_nan=False)
    max_streams: int = Field(8, ge=1)
    # open streams per client address: identities are cheap to rotate (up to
    # identity_burst per address), so this bounds one machine's replay storm; a class behind
    # one NAT or proxy shares it, so it is sized for a class, not for a student
    max_address_streams: int = Field(400, ge=1)
    stream_send_timeout: float = Field(10.0, gt=0, allow_inf_nan=False)
    max_saved: int = Field(200, ge=1)
    max_saved_bytes: int = Field(64_000_000, ge=1)
    # a class (issue 12): students list, read, export and stream only their own sessions
    private_sessions: bool = False

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        # Values given in code win over the environment; no .env files, no secrets dir.
        return init_settings, _MappingEnvSource(settings_cls)

    @field_validator("data_dir")
    @classmethod
    def _expand(cls, value: Path) -> Path:
        return value.expanduser()

    @field_validator("allowed_origins", mode="before")
    @classmethod
    def _origins(cls, value: Any) -> Any:
        items = value.split(",") if isinstance(value, str) else value
        if isinstance(items, (list, tuple)):
            return tuple(_normalise_origin(o) for o in items if isinstance(o, str) and o.strip())
        return items

    @field_validator("trusted_proxies", "allowed_hosts", mode="before")
    @classmethod
    def _comma_list(cls, value: Any) -> Any:
        items = value.split(",") if isinstance(value, str) else value
        if isinstance(items, (list, tuple)):
            return tuple(h.strip() for h in items if isinstance(h, str) and h.strip())
        return items

    @field_validator("trusted_proxies")
    @classmethod
    def _networks(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        for entry in value:
            try:
                ipaddress.ip_network(entry, strict=False)
            except ValueError:
                raise ValueError(f"{entry!r} is not an IP address or network") from None
        return value

    @field_validator("access_code", "instructor_code")
    @classmethod
    def _empty_is_unset(cls, value: str | None) -> str | None:
        return value or None

    @property
    def bucket_size(self) -> float:
        """Token-bucket capacity: ``burst``, or three seconds' worth of ``rate``."""
        return self.burst if self.burst is not None else max(1.0, 3.0 * self.rate)

    @property
    def database_path(self) -> Path:
        """Where the SQLite database lives."""
        return self.data_dir / "pidlab.sqlite3"

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: Any) -> Settings:
        """Read the ``PIDLAB_*`` variables of ``environ`` (default ``os.environ``).

        ``overrides`` (field names, e.g. from command-line flags) win over the
        environment. A bad value raises :class:`SettingsError` naming the variable.
        """
        env = os.environ if environ is None else environ
        values = dict(overrides)
        if "data_dir" not in values and not env.get(ENV_PREFIX + "DATA_DIR", "").strip():
            values["data_dir"] = default_data_dir(env)
        token = _ENVIRON.set(env)
        try:
            return cls(**values)
        except ValidationError as exc:
            raise SettingsError(describe(exc, given=set(overrides))) from None
        finally:
            _ENVIRON.reset(token)


def env_name(field: str) -> str:
    """The environment variable that sets ``field``."""
    info = Settings.model_fields.get(field)
    alias = info.validation_alias if info is not None else None
    return alias if isinstance(alias, str) else ENV_PREFIX + field.upper()


def describe(exc: ValidationError, given: Collection[str] = ()) -> str:
    """One line per error: ``PIDLAB_PORT must be a whole number, got 'abc'``.

    Fields in ``given`` came from code or flags rather than the environment and are
    named as fields.
    """
    lines = []
    for err in exc.errors(include_url=False):
        loc = [str(part) for part in err["loc"]]
        field = loc[0] if loc else ""
        if field in Settings.model_fields or field == "PIDLAB_STREAM_QUEUE":
            field = "stream_queue_frames" if field == "PIDLAB_STREAM_QUEUE" else field
            name = field if field in given else env_name(field)
        else:
            name = "settings"
        lines.append(f"{name} {_wording(err)}")
    return "; ".join(lines)


def _wording(err: Any) -> str:
    kind, ctx, got = err["type"], err.get("ctx") or {}, err.get("input")
    shown = f", got {got!r}" if isinstance(got, (str, int, float)) else ""
    if kind == "int_parsing" or kind == "int_from_float":
        return f"must be a whole number{shown}"
    if kind == "float_parsing":
        return f"must be a number{shown}"
    if kind == "finite_number":
        return f"must be a finite number{shown}"
    if kind in ("greater_than_equal", "greater_than", "less_than_equal", "less_than"):
        word = {"greater_than_equal": "at least", "greater_than": "more than",
                "less_than_equal": "at most", "less_than": "less than"}[kind]
        bound = next(iter(ctx.values()), "?")
        if isinstance(bound, float) and bound.is_integer():
            bound = int(bound)
        return f"must be {word} {bound}{shown}"
    if kind == "value_error":
        return f"{str(ctx.get('error', err['msg']))}{shown}"
    return f"{err['msg'][:1].lower()}{err['msg'][1:]}{shown}"


def _normalise_origin(origin: str) -> str:
    return origin.strip().rstrip("/").lower()
