"""Command line: ``pidlab serve`` (dashboard + API) and ``pidlab run SPEC.json`` (offline jobs)."""

from __future__ import annotations

import argparse
import secrets
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from pidlab import __version__
from pidlab.contract.messages import errors_of, validate
from pidlab.contract.requests import RUN_KINDS, ProbeRequest, SessionRequest, SimulationRequest
from pidlab.core import jobs
from pidlab.core.errors import PidlabError
from pidlab.encoding import dumps, loads

#: sweep and robustness run on Dask (pidlab.service.grid), validated by the core
GRID_KINDS = ("sweep", "robustness")
KINDS = (*RUN_KINDS, *GRID_KINDS)


def _serve(args: argparse.Namespace) -> int:
    from pidlab.service.settings import Settings, SettingsError

    # One source: the PIDLAB_* environment, with --host/--port on top.
    flags = {name: value for name, value in (("host", args.host), ("port", args.port))
             if value is not None}
    try:
        settings = Settings.from_env(**flags)
    except SettingsError as err:
        print(f"pidlab serve: {err}", file=sys.stderr)
        return 2
    from pidlab.server import serve
    from pidlab.service.datadir import DataDirLocked

    try:
        serve(settings, log_level=args.log_level)
    except DataDirLocked as exc:  # another server holds the data directory
        print(f"pidlab serve: {exc}", file=sys.stderr)
        return 1
    return 0


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be between 1 and 65535, got {port}")
    return port


def run_spec(spec: dict[str, Any], progress: Any = None) -> dict[str, Any]:
    """Run one ``{"kind": ..., **body}`` job; return exactly what the API would return."""
    if not isinstance(spec, dict):
        raise PidlabError("the spec must be a JSON object with a 'kind'", ())
    kind = spec.get("kind")
    if kind not in KINDS:
        raise PidlabError(f"must be one of {', '.join(KINDS)}", ("kind",))
    if kind in GRID_KINDS:  # on Dask: an embedded cluster or PIDLAB_DASK_SCHEDULER
        from pidlab.service.grid import run_blocking

        return run_blocking(spec, progress)
    # The same models as the API's, so a mistake gets the same located message.
    body = validate(RUN_KINDS[kind], {k: v for k, v in spec.items() if k != "kind"})
    if isinstance(body, ProbeRequest):
        return jobs.run_probe(body)
    if isinstance(body, SimulationRequest):
        return jobs.run_simulation(body)
    if not isinstance(body, SessionRequest):
        raise PidlabError(f"{kind!r} has no runner", ("kind",))
    run = jobs.prepare_session(body)
    created = datetime.now(timezone.utc).isoformat()
    episodes = []
    for record in run:
        episodes.append(record.to_dict())
        if progress is not None:
            progress(f"episode {record.index}/{run.request['max_episodes']}  "
                     f"cost {record.cost:.6g}  {run.status}")
    summary = run.outcome()
    if progress is not None:
        progress(f"{run.status}: {run.reason}")
    doc = jobs.session_document(secrets.token_urlsafe(24), status=run.status, reason=run.reason,
                                episodes=episodes, summary=summary)
    doc.update(created_at=created, updated_at=datetime.now(timezone.utc).isoformat(), mine=True)
    return doc


def _run(args: argparse.Namespace) -> int:
    try:
        spec = loads(Path(args.spec).read_bytes())
    except OSError as exc:
        print(f"pidlab run: cannot read {args.spec}: {exc.strerror}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"pidlab run: {args.spec} is not valid JSON: {exc}", file=sys.stderr)
        return 2
    try:
        result = run_spec(spec, progress=lambda line: print(line, file=sys.stderr, flush=True))
    except PidlabError as err:
        for error in errors_of(err):  # the API's 422 messages, one line each
            print(f"pidlab run: {error['msg']}", file=sys.stderr)
        return 2
    data = dumps(result, indent=True) + b"\n"
    if args.out:
        Path(args.out).write_bytes(data)
    else:
        sys.stdout.buffer.write(data)
        sys.stdout.flush()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pidlab", description=__doc__)
    parser.add_argument("--version", action="version", version=f"pidlab {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    serve = sub.add_parser("serve", help="start the dashboard and the API")
    serve.add_argument("--host", default=None, help="bind address (default $PIDLAB_HOST or 127.0.0.1)")
    serve.add_argument("--port", type=_port, default=None, help="port (default $PIDLAB_PORT or 8000)")
    serve.add_argument("--log-level", default="info",
                       choices=["critical", "error", "warning", "info", "debug"])
    serve.set_defaults(func=_serve)
    run = sub.add_parser("run", help="run one probe, simulation or session offline")
    run.add_argument("spec", help='JSON file {"kind": "probe" | "simulation" | "session" | "sweep" | '
                     '"robustness", ...body}')
    run.add_argument("--out", help="write the result here instead of stdout")
    run.set_defaults(func=_run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
