"""Schema fuzzing with schemathesis over the OpenAPI schema: no request it can make gets a 5xx. The service runs
without workers (jobs are checked, gated and queued, never generated), so the fuzzing costs no generation."""

from __future__ import annotations

import pytest

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis is not installed (.[test] has it)")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402

from trustmotion.serve.app import create_app  # noqa: E402
from trustmotion.serve.service import ServeSettings, Service  # noqa: E402


def _app():
    import tempfile
    from pathlib import Path

    svc = Service(ServeSettings(store=Path(tempfile.mkdtemp(prefix="trustmotion-fuzz-")), max_queue_rows=100_000))
    svc.load()
    return create_app(svc, start=False)


@pytest.mark.slow
def test_no_request_gets_a_server_error():
    schema = schemathesis.openapi.from_asgi("/openapi.json", _app())
    operations = [result.ok() for result in schema.get_all_operations()]
    assert {op.path for op in operations} >= {"/v1/motions", "/v1/edits", "/v1/motions/{job_id}",
                                              "/v1/safety/classify"}
    for op in operations:

        @given(case=op.as_strategy())
        @settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), database=None)
        def fuzz(case) -> None:  # noqa: ANN001 - a schemathesis Case
            case.call_and_validate(checks=[not_a_server_error])

        fuzz()
