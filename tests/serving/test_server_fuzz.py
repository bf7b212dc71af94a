"""schemathesis over the checked-in OpenAPI schema, against a real uvicorn: no 5xx anywhere."""

from __future__ import annotations

import json

import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from agent_runtime.policies.random_policy import RandomPolicy
from server import ServerSettings, create_app
from tests.conftest import REPO
from tests.fakes.live_server import serve

schema = schemathesis.openapi.from_dict(json.loads((REPO / "docs" / "openapi.json").read_text()))


@pytest.fixture(scope="module")
def base_url():
    app = create_app(ServerSettings(access_log=False, session_ttl_s=60), policy=RandomPolicy())
    with serve(app) as url:
        yield url


@schema.parametrize()
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors(case, base_url):
    case.call_and_validate(base_url=base_url, checks=[not_a_server_error])
