"""Property-based run over the OpenAPI schema with an admin token (schemathesis): no request, valid or
not, makes the API answer with a server error (5xx), and every answer conforms to the document: its status
is one the operation declares, its media type too (problem+json for errors), its body matches the schema.
Bounded: a few examples per operation, so it runs in CI in well under a minute. The API runs as its own
process (``python -m campus_config_api``)."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import (
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

from tests.support.config_api_process import api_env, config_api
from tests.support.servers import InfluxDB1, Mosquitto, OidcProvider, Redis, free_port

pytestmark = pytest.mark.integration

EXAMPLES_PER_OPERATION = 4
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]
START_TIMEOUT_S = 30.0
#: Waits for a detector that does not exist here; its 504 is the correct answer, not a server fault.
EXCLUDED = [("POST", "/api/v1/cameras/{camera_id}/snapshot")]


@pytest.fixture(scope="module")
def api_process(
    tmp_path_factory: pytest.TempPathFactory,
    mosquitto: Mosquitto,
    redis_server: Redis,
    oidc: OidcProvider,
    influxdb1: InfluxDB1,
) -> Iterator[str]:
    port = free_port()
    history_db = f"st_{uuid.uuid4().hex[:8]}"
    influxdb1.create_database(history_db)  # the history endpoints read a real (empty) InfluxDB
    tmp = tmp_path_factory.mktemp("schemathesis")
    env = api_env(
        instance="schemathesis",
        port=port,
        database=tmp / "config.db",
        redis=redis_server,
        redis_prefix=f"st{uuid.uuid4().hex[:6]}",
        mosquitto=mosquitto,
        topic_root=f"t-{uuid.uuid4().hex[:8]}/campus/v1",
        oidc=oidc,
        CAMPUS_CONFIG_API_COMMAND_WAIT_S="0.5",
        CAMPUS_CONFIG_API_LOG_LEVEL="WARNING",
        CAMPUS_CONFIG_API_HISTORY__URL=influxdb1.url,
        CAMPUS_CONFIG_API_HISTORY__DATABASE=history_db,
    )
    with config_api(env, tmp / "api.log", start_timeout_s=START_TIMEOUT_S) as api:
        yield api.base
    assert api.exit_code == 0, (
        f"the config service exited with {api.exit_code} on SIGTERM:\n{api.log.read_text()[-2000:]}"
    )


def test_no_server_errors(api_process: str, oidc: OidcProvider) -> None:
    """Every operation, a few generated requests each (valid and invalid), with an admin token.

    The operations are driven one by one with hypothesis (schemathesis' own pytest plugin does not work
    with pytest 9 yet: it reads a private ``_nodeid``)."""
    api_schema: Any = schemathesis.openapi.from_url(f"{api_process}/openapi.json")
    for method, path in EXCLUDED:
        api_schema = api_schema.exclude(method=method, path=path)
    headers = {"Authorization": f"Bearer {oidc.token('campus-admin')}"}
    failures: list[str] = []
    operations = 0
    statuses: list[int] = []
    for result in api_schema.get_all_operations():
        operation = result.ok()  # raises for an operation whose schema cannot be used
        operations += 1

        @given(case=operation.as_strategy())
        @settings(
            max_examples=EXAMPLES_PER_OPERATION,
            deadline=None,
            derandomize=True,
            database=None,
            suppress_health_check=list(HealthCheck),
        )
        def run(case: Any) -> None:
            response = case.call_and_validate(headers=headers, checks=CHECKS, timeout=10)
            statuses.append(response.status_code)

        try:
            run()
        except Exception as exc:
            failures.append(f"{operation.method.upper()} {operation.path}: {exc}")
    assert operations > 30
    assert len(statuses) >= 2 * operations  # it really sent requests
    assert any(200 <= code < 300 for code in statuses)  # and some of them were accepted
    assert not failures, "\n\n".join(failures)
