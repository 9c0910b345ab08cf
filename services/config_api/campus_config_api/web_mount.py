"""The admin web app (a static single-page app in ``web/``, no build step) on the config API's server.

``mount_web(app, settings)`` adds:

- ``GET /`` -> ``web/index.html`` and ``GET /web/...`` -> the app's ES modules, CSS and icons, with a
  content security policy that allows only this origin and the OIDC provider's (for discovery and the token
  exchange): no inline script, no CDN;
- ``GET /web/config.json`` -> what the app needs to sign in (issuer, public client id, scope, optional
  resource indicator) and the JSON Schema of ``CameraConfig`` (the settings form is generated from it);
- ``POST /web/calibration-fit`` -> the reprojection error of clicked image/map point pairs, computed by
  ``campus_shared.mapping`` (the same fit the tracker uses). It reads and stores nothing, so like
  ``/healthz`` it needs no token.

Public paths (no bearer token): everything under ``/web/`` and ``/`` itself; the data stays behind the API.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from campus_shared.config import CameraConfig, PointPair
from campus_shared.mapping import MappingError, fit_homography
from fastapi import FastAPI
from fastapi.responses import FileResponse, JSONResponse
from pydantic import BaseModel, ConfigDict, Field
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from campus_config_api.settings import ConfigApiSettings

#: The folder of the app's static files.
WEB_DIR = Path(__file__).resolve().parent / "web"
#: URL prefix of the static files.
WEB_PREFIX = "/web"
#: Public OIDC client of the app when the settings name none (the Keycloak realm's SPA client).
DEFAULT_SPA_CLIENT_ID = "campus-spa"
#: Scopes the app asks for.
DEFAULT_SPA_SCOPE = "openid profile"
#: Paths without an access policy that this module adds (see ``campus_config_api.app.PUBLIC_PATHS``).
WEB_PUBLIC_PATHS = frozenset({"/", f"{WEB_PREFIX}/config.json", f"{WEB_PREFIX}/calibration-fit"})


class CalibrationFitIn(BaseModel):
    """Clicked point pairs (image: normalised (x, y) in [0, 1]; map: metres in the campus frame)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    pairs: list[PointPair] = Field(min_length=1, max_length=200)


class CalibrationFitOut(BaseModel):
    """How well a homography fitted to the pairs reproduces them (map metres)."""

    model_config = ConfigDict(frozen=True)
    ok: bool
    problem: str | None = None
    errors_m: list[float] = Field(default_factory=list, description="per pair, metres")
    inliers: list[bool] = Field(default_factory=list, description="per pair: kept by RANSAC")
    rms_m: float | None = Field(None, description="root mean square over the inliers, metres")
    median_m: float | None = None
    max_m: float | None = None


def content_security_policy(issuer: str) -> str:
    """The app's CSP: this origin, plus the provider's origin for ``fetch`` (discovery, token)."""
    parts = urlsplit(issuer)
    provider = f"{parts.scheme}://{parts.netloc}" if parts.scheme and parts.netloc else ""
    connect = " ".join(p for p in ("'self'", provider) if p)
    return (
        "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
        f"connect-src {connect}; form-action 'self'; base-uri 'none'; object-src 'none'; "
        "frame-ancestors 'none'"
    )


class _WithHeaders:
    """Adds fixed headers to every response of an ASGI app (the static files)."""

    def __init__(self, app: ASGIApp, headers: dict[str, str]) -> None:
        self.app = app
        self.headers = [(k.lower().encode(), v.encode()) for k, v in headers.items()]

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        async def send_with(message: Message) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), *self.headers]}
            await send(message)

        await self.app(scope, receive, send_with)


def web_client_config(settings: ConfigApiSettings) -> dict[str, Any]:
    """What ``/web/config.json`` answers (no secrets: the SPA is a public client)."""
    oidc = settings.oidc
    return {
        "api": "/api/v1",
        "oidc": {
            "issuer": oidc.issuer,
            "client_id": getattr(oidc, "spa_client_id", DEFAULT_SPA_CLIENT_ID),
            "scope": getattr(oidc, "spa_scope", DEFAULT_SPA_SCOPE),
            "resource": getattr(oidc, "spa_resource", None),
            "roles_claim": oidc.roles_claim,
        },
        "camera_schema": CameraConfig.model_json_schema(),
        "map": {"north_deg": settings.map_north_deg},
    }


def mount_web(app: FastAPI, settings: ConfigApiSettings) -> None:
    """Serve the admin app on ``app`` (idempotent: a second call does nothing)."""
    if getattr(app.state, "web_mounted", False):
        return
    app.state.web_mounted = True
    csp = content_security_policy(settings.oidc.issuer)
    headers = {"Content-Security-Policy": csp, "Cache-Control": "no-cache"}
    client_config = web_client_config(settings)

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(WEB_DIR / "index.html", media_type="text/html", headers=headers)

    @app.get(f"{WEB_PREFIX}/config.json", include_in_schema=False)
    async def config_json() -> JSONResponse:
        return JSONResponse(client_config, headers={"Cache-Control": "no-cache"})

    @app.post(f"{WEB_PREFIX}/calibration-fit", tags=["web app"])
    async def calibration_fit(body: CalibrationFitIn) -> CalibrationFitOut:
        """Reprojection error of image/map point pairs (a homography needs at least 4)."""
        try:
            fit = fit_homography([p.image for p in body.pairs], [p.map_m for p in body.pairs])
        except MappingError as exc:
            return CalibrationFitOut(ok=False, problem=str(exc))
        return CalibrationFitOut(
            ok=True,
            errors_m=[round(float(e), 4) for e in fit.errors_m],
            inliers=[bool(i) for i in fit.inliers],
            rms_m=round(fit.rms_m, 4),
            median_m=round(fit.median_m, 4),
            max_m=round(fit.max_m, 4),
        )

    app.mount(WEB_PREFIX, _WithHeaders(StaticFiles(directory=WEB_DIR), headers), name="web")
