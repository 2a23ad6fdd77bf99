"""Property-based tests from the OpenAPI schema: no 5xx, and every response matches its schema."""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import response_schema_conformance

from pidlab.service.settings import Settings

from .support import LiveServer, ThreadServer

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    ts = ThreadServer(Settings(data_dir=tmp_path_factory.mktemp("fuzz"), rate=1e6,
                               shutdown_timeout=30))
    server = ts.start()
    yield server
    server.close_clients()
    ts.stop()


@pytest.fixture(scope="module")
def api_schema(live: LiveServer) -> Any:
    return schemathesis.openapi.from_url(f"{live.url}/openapi.json")


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@settings(max_examples=int(os.environ.get("PIDLAB_FUZZ_EXAMPLES", "25")), deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
def test_api_conforms_to_its_schema(case: Any) -> None:
    case.call_and_validate(checks=[not_a_server_error, response_schema_conformance], timeout=60)
