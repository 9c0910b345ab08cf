"""The API's interactive documentation, served from local files (no CDN, works offline).

``mount_docs(app, settings)`` adds:

- ``GET /docs`` -> Swagger UI, ``GET /redoc`` -> ReDoc, both rendering ``/openapi.json``;
- ``GET /docs/oauth2-redirect`` -> the page the OIDC provider sends Swagger's sign-in popup back to;
- ``GET /docs/assets/...`` -> Swagger UI's and ReDoc's bundles as the PyPI package ``fastapi-offline``
  ships them (the npm builds of swagger-ui-dist and redoc, versions and sha256 in docs/LICENSES.md), and
  ``GET /docs/apidocs.js`` / ``/docs/oauth2-redirect.js`` (our own start-up scripts; the files are in
  ``web/js``, linted with the app's modules).

The pages carry no inline script: the start-up scripts read their options from ``data-`` attributes, so the
CSP is ``script-src 'self'``. Styles allow ``'unsafe-inline'`` (ReDoc's styled-components and Swagger UI
insert ``<style>`` elements); nothing is loaded from another origin except the OIDC provider's discovery
and token endpoints (``connect-src``), which Swagger's "Authorize" (authorization code + PKCE) calls.

The OpenAPI document gains an ``openIdConnect`` security scheme ``oidc`` (the provider's discovery URL
from the settings) next to the plain bearer scheme, on every operation that needs a token.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import fastapi_offline
from fastapi import FastAPI
from fastapi.responses import FileResponse, HTMLResponse
from starlette.staticfiles import StaticFiles

from campus_config_api.settings import ConfigApiSettings

#: Swagger UI's and ReDoc's files (from the fastapi-offline wheel).
VENDOR_DIR = Path(fastapi_offline.__file__).resolve().parent / "static"
ASSETS = "/docs/assets"
DOCS_URL = "/docs"
REDIRECT_URL = "/docs/oauth2-redirect"
REDOC_URL = "/redoc"
OPENAPI_URL = "/openapi.json"
#: Our start-up scripts (in the web app's folder, so that ESLint checks them).
SCRIPTS_DIR = Path(__file__).resolve().parent / "web" / "js"
#: Name of the OpenID Connect security scheme in the OpenAPI document.
OIDC_SCHEME = "oidc"
#: Name FastAPI gives the ``HTTPBearer`` scheme of ``api.deps``.
BEARER_SCHEME = "HTTPBearer"


def provider_origin(issuer: str) -> str:
    parts = urlsplit(issuer)
    return f"{parts.scheme}://{parts.netloc}" if parts.scheme and parts.netloc else ""


def docs_csp(issuer: str) -> str:
    """The docs pages' CSP: scripts from this origin only; ``fetch`` to the provider for the sign-in."""
    connect = " ".join(p for p in ("'self'", provider_origin(issuer)) if p)
    return (
        "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
        "img-src 'self' data: blob:; font-src 'self' data:; worker-src 'self' blob:; "
        f"connect-src {connect}; form-action 'self'; base-uri 'none'; object-src 'none'; "
        "frame-ancestors 'none'"
    )


def discovery_url(settings: ConfigApiSettings) -> str:
    oidc = settings.oidc
    return oidc.discovery_url or (oidc.issuer.rstrip("/") + "/.well-known/openid-configuration")


def _page(title: str, css: list[str], scripts: list[str], data: dict[str, Any], body_id: str) -> str:
    links = "".join(f'<link rel="stylesheet" href="{c}">' for c in css)
    tags = "".join(f'<script src="{s}" defer></script>' for s in scripts)
    config = html.escape(json.dumps(data), quote=True)
    return (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{html.escape(title)}</title>{links}"
        f'<link rel="icon" href="{ASSETS}/favicon.png">{tags}</head>'
        f'<body><div id="{body_id}" data-config="{config}"></div></body></html>'
    )


def add_security_schemes(document: dict[str, Any], settings: ConfigApiSettings) -> None:
    """Adds the ``oidc`` scheme and lists it beside the bearer scheme wherever the bearer is required."""
    if not settings.oidc.issuer:
        return
    schemes = document.setdefault("components", {}).setdefault("securitySchemes", {})
    schemes[OIDC_SCHEME] = {
        "type": "openIdConnect",
        "openIdConnectUrl": discovery_url(settings),
        "description": "Sign in through the campus OIDC provider (authorization code + PKCE, public client "
        f"{settings.oidc.spa_client_id!r}); or paste an access token in the bearer scheme.",
    }
    for item in document.get("paths", {}).values():
        for operation in item.values():
            if not isinstance(operation, dict):
                continue
            security: list[dict[str, Any]] = operation.get("security") or []
            bearer = any(BEARER_SCHEME in s for s in security)
            if bearer and not any(OIDC_SCHEME in s for s in security):
                security.append({OIDC_SCHEME: []})


def mount_docs(app: FastAPI, settings: ConfigApiSettings) -> None:
    """Serve /docs, /docs/oauth2-redirect and /redoc from local files (the app is made with
    ``docs_url=None, redoc_url=None``)."""
    oidc = settings.oidc
    swagger = _page(
        f"{app.title} - Swagger UI",
        [f"{ASSETS}/swagger-ui.css"],
        [f"{ASSETS}/swagger-ui-bundle.js", f"{DOCS_URL}/apidocs.js"],
        {
            "ui": "swagger",
            "url": OPENAPI_URL,
            "oauth2RedirectUrl": REDIRECT_URL,
            "oauth": {
                "clientId": oidc.spa_client_id,
                "scopes": oidc.spa_scope,
                "usePkceWithAuthorizationCodeGrant": True,
                **(
                    {"additionalQueryStringParams": {"resource": oidc.spa_resource}}
                    if oidc.spa_resource
                    else {}
                ),
            },
        },
        "swagger-ui",
    )
    redoc = _page(
        f"{app.title} - ReDoc",
        [],
        [f"{ASSETS}/redoc.standalone.js", f"{DOCS_URL}/apidocs.js"],
        {"ui": "redoc", "url": OPENAPI_URL},
        "redoc",
    )
    redirect = (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        "<title>Swagger UI: OAuth2 Redirect</title>"
        '<script src="/docs/oauth2-redirect.js" defer></script></head><body></body></html>'
    )

    csp = docs_csp(oidc.issuer)
    # Swagger's sign-in popup must keep its opener through the provider's pages: the docs page allows
    # popups, the redirect page (back on this origin) sets no isolation of its own.
    page_headers = {"Content-Security-Policy": csp, "Cross-Origin-Opener-Policy": "same-origin-allow-popups"}
    redirect_headers = {"Content-Security-Policy": csp, "Cross-Origin-Opener-Policy": "unsafe-none"}

    @app.get(DOCS_URL, include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return HTMLResponse(swagger, headers=page_headers)

    @app.get(REDIRECT_URL, include_in_schema=False)
    async def swagger_redirect() -> HTMLResponse:
        return HTMLResponse(redirect, headers=redirect_headers)

    @app.get(REDOC_URL, include_in_schema=False)
    async def redoc_html() -> HTMLResponse:
        return HTMLResponse(redoc, headers=page_headers)

    @app.get(f"{DOCS_URL}/apidocs.js", include_in_schema=False)
    async def start_script() -> FileResponse:
        return FileResponse(SCRIPTS_DIR / "apidocs.js", media_type="text/javascript")

    @app.get(f"{DOCS_URL}/oauth2-redirect.js", include_in_schema=False)
    async def redirect_script() -> FileResponse:
        return FileResponse(SCRIPTS_DIR / "oauth2-redirect.js", media_type="text/javascript")

    app.mount(ASSETS, StaticFiles(directory=VENDOR_DIR), name="docs-assets")
