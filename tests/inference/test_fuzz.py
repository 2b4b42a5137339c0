"""Schemathesis fuzzing of the app's OpenAPI: no 5xx, responses as documented."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, given, settings

SHORT = int(os.environ.get("FSG_FUZZ_EXAMPLES", "50"))


def run_fuzz(url: str, total_examples: int) -> dict[str, int]:
    """Fuzz every operation with schema-conforming (positive) and schema-violating (negative) cases;
    POST /v1/grasp gets `total_examples`. Returns the cases run per operation."""
    import schemathesis
    from schemathesis import GenerationMode

    schema = schemathesis.openapi.from_url(url + "/openapi.json")
    ops = [r.ok() for r in schema.get_all_operations()]
    counts: dict[str, int] = {}
    for op in ops:
        label = f"{op.method.upper()} {op.path}"
        if op.path == "/grasp":  # same handler as /v1/grasp; a share of the examples
            n = max(10, total_examples // 5)
        elif op.path == "/v1/grasp":
            n = total_examples
        else:
            n = 10
        counts[label] = 0
        _fuzz_op(op, url, label, n - n // 2, counts, GenerationMode.POSITIVE)
        if op.path in ("/grasp", "/v1/grasp"):  # the others have no input to violate
            _fuzz_op(op, url, label, n // 2, counts, GenerationMode.NEGATIVE)
    return counts


def _fuzz_op(op, url: str, label: str, n: int, counts: dict[str, int], mode) -> None:
    from schemathesis.checks import not_a_server_error, response_schema_conformance, status_code_conformance

    @settings(max_examples=n, deadline=None, database=None, derandomize=True,
                  suppress_health_check=list(HealthCheck))
    @given(case=op.as_strategy(generation_mode=mode))
    def fuzz(case):
        counts[label] += 1
        case.call_and_validate(base_url=url, checks=[not_a_server_error, status_code_conformance,
                                                      response_schema_conformance], timeout=30)

    fuzz()


def test_fuzz_short(server):
    counts = run_fuzz(server.url, SHORT)
    assert counts["POST /v1/grasp"] >= SHORT * 0.8, counts


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_fuzz_long(server):
    counts = run_fuzz(server.url, 1000)
    assert sum(counts.values()) >= 1000, counts
