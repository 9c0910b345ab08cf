"""The error answers in the OpenAPI document: every operation declares the RFC 9457 problem details it can
answer with (``application/problem+json``, the ``Problem`` schema, one example each), so that generated
clients and the schemathesis run know them.

Which statuses an operation declares follows from what it has (the same rules the handlers follow):

- a bearer token required (``security``): 401 (no token, or one that does not verify), 403 (roles or device
  camera do not allow it), 503 (the OIDC provider could not be reached to verify the token);
- parameters or a body: 422 (the request does not validate: the field's location in ``errors``);
- a body: 413 (``max_body_bytes``);
- a camera, revision, zone, line or snapshot in the path: 404;
- a write (POST, PUT, DELETE): 409 (exists already, or ``base_rev`` is no longer the head);
- an area plan's image upload is a write without ``base_rev`` and no conflict: ``NO_CONFLICT``;
- ``EXTRA`` lists the operation-specific ones (a snapshot waits for a detector: 503, 504; an association's
  body names cameras: 404).
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from campus_config_api.http import PROBLEM_BASE, PROBLEM_JSON

WRITE_METHODS = frozenset({"post", "put", "delete", "patch"})
#: Writes that cannot conflict (no revision, nothing that exists already).
NO_CONFLICT = frozenset(
    {
        ("put", "/api/v1/areas/{area}/plan/image"),
        ("put", "/api/v1/areas/{area}/plan/placement"),
        ("delete", "/api/v1/areas/{area}/plan"),
    }
)
#: Operation-specific statuses, by (method, path).
EXTRA: dict[tuple[str, str], tuple[int, ...]] = {
    ("post", "/api/v1/cameras/{camera_id}/snapshot"): (503, 504),
    ("post", "/api/v1/services/refresh"): (503,),
    # the body names the cameras (and lines)
    ("post", "/api/v1/associations"): (404,),
    ("post", "/api/v1/associations/delete"): (404,),
}


class FieldError(BaseModel):
    """One invalid field of the request."""

    model_config = ConfigDict(frozen=True)
    path: str = Field(description="dotted location, list indexes as numbers, e.g. zones.0.polygon")
    pointer: str = Field(description="the same as a JSON Pointer, e.g. /zones/0/polygon")
    detail: str = Field(description="what is wrong with it")


class Problem(BaseModel):
    """RFC 9457 problem details (media type application/problem+json)."""

    model_config = ConfigDict(frozen=True)
    type: str = Field(description=f"a URN {PROBLEM_BASE}SLUG naming the kind of problem")
    title: str
    status: int
    detail: str
    instance: str | None = Field(None, description="the request path")
    errors: list[FieldError] | None = Field(None, description="invalid fields (422 only)")


def _example(status: int, slug: str, title: str, detail: str, **more: Any) -> dict[str, Any]:
    return {
        "type": PROBLEM_BASE + slug,
        "title": title,
        "status": status,
        "detail": detail,
        "instance": "/api/v1/cameras/cam1/config",
        **more,
    }


#: Description and example of each status.
STATUSES: dict[int, tuple[str, dict[str, Any]]] = {
    401: (
        "No bearer token, or one that does not verify (signature, issuer, audience, expiry)",
        _example(401, "unauthorized", "Unauthorized", "the token has expired"),
    ),
    403: (
        "The token's roles (or device camera) do not allow this request",
        _example(403, "forbidden", "Forbidden", "this needs the admin role"),
    ),
    404: (
        "The camera (or revision, zone, line, association, snapshot) does not exist",
        _example(404, "not-found", "Not found", "camera 'cam9' does not exist"),
    ),
    409: (
        "It exists already, or the camera's head is no longer the base_rev the change was based on",
        _example(409, "conflict", "Conflict", "camera cam1 is at revision 4, not 3: reload and try again"),
    ),
    413: (
        "The request body is larger than the API accepts",
        _example(413, "too-large", "Content too large", "request bodies are limited to 1048576 bytes"),
    ),
    422: (
        "The request (or the configuration it makes) does not validate; errors name the fields",
        _example(
            422,
            "invalid-config",
            "Invalid configuration",
            "the configuration does not validate",
            errors=[
                {
                    "path": "detector.conf_thres",
                    "pointer": "/detector/conf_thres",
                    "detail": "Input should be less than or equal to 1",
                }
            ],
        ),
    ),
    503: (
        "A server the API depends on (OIDC provider, broker, Redis, a detector) failed or is away",
        _example(503, "unavailable", "Service unavailable", "OIDC provider request failed"),
    ),
    504: (
        "A device did not answer in time",
        _example(504, "timeout", "Gateway timeout", "no snapshot from cam1 within 10 s"),
    ),
}


def statuses_of(method: str, path: str, operation: dict[str, Any]) -> list[int]:
    """The error statuses ``operation`` declares (see the module's rules)."""
    params = operation.get("parameters", [])
    has_body = "requestBody" in operation
    out: set[int] = set(EXTRA.get((method, path), ()))
    if operation.get("security"):
        out |= {401, 403, 503}
    if params or has_body:
        out.add(422)
    if has_body:
        out.add(413)
    if any(p.get("in") == "path" for p in params):
        out.add(404)
    if method in WRITE_METHODS and operation.get("security") and (method, path) not in NO_CONFLICT:
        out.add(409)
    if (method, path) == ("put", "/api/v1/areas/{area}/plan/image"):
        out |= {413, 422}  # its body is raw bytes (no requestBody parameters FastAPI would see)
    return sorted(out)


def declare_error_responses(document: dict[str, Any]) -> None:
    """Adds ``Problem`` to the components and the error responses to every operation, replacing FastAPI's
    default 422 (``HTTPValidationError``, a shape this API never answers with)."""
    schemas = document.setdefault("components", {}).setdefault("schemas", {})
    defs = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
    for name, schema in defs.pop("$defs", {}).items():
        schemas.setdefault(name, schema)
    schemas["Problem"] = defs
    for name in ("HTTPValidationError", "ValidationError"):
        schemas.pop(name, None)
    ref = {"$ref": "#/components/schemas/Problem"}
    for path, item in document.get("paths", {}).items():
        for method, operation in item.items():
            if not isinstance(operation, dict) or "responses" not in operation:
                continue
            responses = operation["responses"]
            for status in statuses_of(method, path, operation):
                description, example = STATUSES[status]
                responses[str(status)] = {
                    "description": description,
                    "content": {PROBLEM_JSON: {"schema": ref, "example": {**example, "instance": path}}},
                }
