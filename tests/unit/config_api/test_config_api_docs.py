"""The API docs without a CDN: Swagger UI and ReDoc from the packaged files, a CSP without inline scripts,
the OIDC sign-in scheme, and every operation's problem-details error responses in the OpenAPI document."""

from __future__ import annotations

import re
from typing import Any

import httpx
from campus_config_api.api_docs import OIDC_SCHEME

from tests.unit.config_api.test_config_api_http import ISSUER, _app


async def _get(app: Any, path: str) -> httpx.Response:
    async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t") as client:
        return await client.get(path)


async def test_docs_pages_load_only_local_files_with_a_csp_without_inline_scripts() -> None:
    app = _app()
    for path in ("/docs", "/redoc"):
        page = await _get(app, path)
        assert page.status_code == 200, path
        assert "<script>" not in page.text  # no inline script
        assert "cdn." not in page.text
        assert "https://" not in page.text.split("data-config")[0]
        csp = page.headers["content-security-policy"]
        script_src = re.search(r"script-src ([^;]*);", csp)
        assert script_src is not None
        assert script_src.group(1) == "'self'", csp
        assert f"connect-src 'self' {ISSUER.split('/realms')[0]};" in csp
        for src in re.findall(r'(?:src|href)="([^"]+)"', page.text):
            assert src.startswith("/"), src
            asset = await _get(app, src)
            assert asset.status_code == 200, src
            assert len(asset.content) > 100, src
    redirect = await _get(app, "/docs/oauth2-redirect")
    assert redirect.status_code == 200
    assert "<script>" not in redirect.text
    assert redirect.headers["cross-origin-opener-policy"] == "unsafe-none"
    bundle = await _get(app, "/docs/assets/swagger-ui-bundle.js")
    assert "SwaggerUIBundle" in bundle.text


async def test_docs_off_serves_nothing() -> None:
    app = _app(docs_enabled=False)
    for path in ("/docs", "/redoc", "/openapi.json", "/docs/assets/swagger-ui.css"):
        assert (await _get(app, path)).status_code in (401, 404), path


def test_openapi_declares_oidc_sign_in_and_problem_responses() -> None:
    document = _app().openapi()
    scheme = document["components"]["securitySchemes"][OIDC_SCHEME]
    assert scheme["type"] == "openIdConnect"
    assert scheme["openIdConnectUrl"] == f"{ISSUER}/.well-known/openid-configuration"
    assert "HTTPValidationError" not in document["components"]["schemas"]
    problem = document["components"]["schemas"]["Problem"]
    assert {"type", "title", "status", "detail"} <= set(problem["required"])
    checked = 0
    for path, item in document["paths"].items():
        for method, operation in item.items():
            responses = operation["responses"]
            errors = {int(s) for s in responses if int(s) >= 400}
            if operation.get("security"):
                assert {"oidc": []} in operation["security"], (method, path)
                assert {401, 403, 503} <= errors, (method, path)
            if "{camera_id}" in path:
                assert 404 in errors, (method, path)
            if "requestBody" in operation:
                assert {413, 422} <= errors, (method, path)
            if method in ("post", "put", "delete") and operation.get("security") and "/areas/" not in path:
                assert 409 in errors, (method, path)
            for status in errors:
                content = responses[str(status)]["content"]
                assert list(content) == ["application/problem+json"], (method, path, status)
                assert content["application/problem+json"]["schema"] == {
                    "$ref": "#/components/schemas/Problem"
                }
                assert content["application/problem+json"]["example"]["status"] == status
                checked += 1
    assert checked > 150
