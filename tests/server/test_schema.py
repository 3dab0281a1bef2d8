"""Property-based checks against the server's own /openapi.json: no 5xx and no off-schema response.

The schema is fetched from the running server over HTTP, and every generated case is sent to it over
HTTP; both valid (positive) and invalid (negative) requests are generated for every operation.
"""

from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.core.result import Err, Ok
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from server.runner import BackgroundServer
from tests.server.conftest import API_KEY

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
]


def test_api_conforms_to_its_own_schema(server: BackgroundServer) -> None:
    schema = schemathesis.openapi.from_url(f"{server.base_url}/openapi.json")
    results = list(schema.get_all_operations())
    assert not [r.err() for r in results if isinstance(r, Err)], "the server's own schema is invalid"
    operations = [r.ok() for r in results if isinstance(r, Ok)]
    assert {op.label for op in operations} >= {
        "POST /v1/grasps",
        "POST /v1/grasps/visualize",
        "GET /v1/model",
    }
    # Every operation equally likely, so 80 examples reach each one however large its schema grows.
    cases = st.one_of(
        [
            op.as_strategy(mode)
            for op in operations
            for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE)
        ]
    )
    seen: set[str] = set()

    @given(case=cases)
    @settings(max_examples=80, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
    def call(case: schemathesis.Case) -> None:
        seen.add(case.operation.label)
        case.call_and_validate(checks=CHECKS, timeout=30)

    call()
    assert seen == {op.label for op in operations}


def test_200_generated_requests_with_the_key_get_no_5xx(keyed_server: BackgroundServer) -> None:
    # A bounded run over the keyed server's /openapi.json: generated and invalid requests, all with the
    # key, so they reach the routes behind admission.
    schema = schemathesis.openapi.from_url(
        f"{keyed_server.base_url}/openapi.json", headers={"X-API-Key": API_KEY}
    )
    cases = st.one_of(
        schema.as_strategy(GenerationMode.POSITIVE), schema.as_strategy(GenerationMode.NEGATIVE)
    )
    statuses: list[int] = []

    @given(case=cases)
    @settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
    def call(case: schemathesis.Case) -> None:
        statuses.append(case.call(headers={"X-API-Key": API_KEY}, timeout=30).status_code)

    call()
    assert len(statuses) >= 150, len(statuses)
    assert [status for status in statuses if status >= 500] == []
    assert any(status == 200 for status in statuses)
