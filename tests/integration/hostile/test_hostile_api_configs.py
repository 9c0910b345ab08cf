"""Issue 14, attacks 5-7 against ``python -m campus_config_api`` as a process (SQLite, the session's
Mosquitto, Redis and OIDC provider), as an admin:

5. configs an edge box cannot run (a class id of 10^40, a 32000x32000 network input, negative or 10^12
   frame sizes, 100 000 classes, a 500 kB broker host, NaN / Infinity in calibration and tracker fields,
   a model outside the models folder) were accepted, saved and published; now each is a 422 naming the
   field, and nothing is saved;
6. camera sources that read local files (``file://``, ffmpeg's ``concat:`` / ``subfile,``), reach the box's
   loopback, or carry credentials were accepted; now each is a 422 on ``source``, credentials go by the
   name of a secret the box holds (``source_secret``);
7. integers >= 2^63 in the revision parameters were 500s (the database's integer overflowed); now every
   integer of the API, in a query, a path or a body, has bounds and is a 422 naming its field.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.integration.faults.procs import Processes
from tests.integration.hostile.api_process import ApiProcess, api_process
from tests.support.servers import Mosquitto, OidcProvider, Redis

pytestmark = pytest.mark.integration

CAM = "cam1"
BASE: dict[str, Any] = {
    "camera_id": CAM,
    "name": "Gate",
    "zones": [{"name": "entrance", "polygon": [[0.1, 0.1], [0.5, 0.1], [0.5, 0.6]]}],
    "lines": [{"name": "gate", "start": [0.0, 0.5], "end": [1.0, 0.5]}],
    "map_calibration": {"method": "seed"},
}
HUGE = 2**63


@pytest.fixture(scope="module")
def api(
    tmp_path_factory: pytest.TempPathFactory, mosquitto: Mosquitto, redis_server: Redis, oidc: OidcProvider
) -> Iterator[ApiProcess]:
    tmp: Path = tmp_path_factory.mktemp("api-configs")
    processes = Processes(tmp)
    try:
        for running in api_process(tmp, mosquitto, redis_server, oidc, processes):
            running.create(BASE)
            yield running
    finally:
        processes.stop_all()


def _with(path: str, value: Any) -> dict[str, Any]:
    """``BASE`` with the dotted ``path`` set to ``value`` (lists indexed by number)."""
    doc = copy.deepcopy(BASE)
    node: Any = doc
    parts = path.split(".")
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return doc


def _head(api: ApiProcess) -> int:
    r = api.http.get(f"/api/v1/cameras/{CAM}/config")
    assert r.status_code == 200, r.text
    return int(r.json()["revision"])


def _assert_refused(api: ApiProcess, document: dict[str, Any], field: str) -> None:
    before = _head(api)
    # json.dumps writes NaN and Infinity as bare tokens (as an attacker's client would; httpx refuses to)
    body = json.dumps(document).encode()
    headers = {"Content-Type": "application/json"}
    r = api.http.put(f"/api/v1/cameras/{CAM}/config", content=body, headers=headers)
    assert r.status_code == 422, f"{field}: answered {r.status_code}: {r.text[:500]}"
    paths = [e["path"] for e in r.json().get("errors", [])]
    assert any(p == field or p.startswith(field + ".") for p in paths), (field, r.json())
    assert _head(api) == before, "a refused config must not be saved"


# -- attack 5: configs that crash or blind the edge ----------------------------------------------------------
UNRUNNABLE: list[tuple[str, Any, str]] = [
    ("detector.classes", [10**40], "detector.classes"),
    ("detector.classes", list(range(100_000)), "detector.classes"),
    ("detector.classes", [80], "detector.classes"),  # the model has 80 classes: 0-79
    ("detector.classes", [-1], "detector.classes"),
    ("detector.input_size_hw", [32000, 32000], "detector.input_size_hw"),
    ("detector.input_size_hw", [32, 32], "detector.input_size_hw"),
    ("detector.model", "../../../etc/passwd", "detector.model"),
    ("detector.embedding_model", "/etc/shadow", "detector.embedding_model"),
    ("frame_size_px", [-640, 480], "frame_size_px"),
    ("frame_size_px", [10**12, 720], "frame_size_px"),
    ("broker_host", "b" * 500_000, "broker_host"),
    ("map_calibration.angle_deg", math.nan, "map_calibration.angle_deg"),
    ("map_calibration.offset", [math.inf, 0.0], "map_calibration.offset"),
    ("map_calibration.scale", [1e308, 1e308], "map_calibration.scale"),
    ("tracker.min_box_area", math.inf, "tracker.min_box_area"),
    ("tracker.std_weight_position", math.inf, "tracker.std_weight_position"),
    ("zones.0.capacity", HUGE, "zones.0.capacity"),
    (
        "zones",
        [{"name": f"z{i}", "polygon": [[0.1, 0.1], [0.5, 0.1], [0.5, 0.6]]} for i in range(65)],
        "zones",
    ),
]


@pytest.mark.parametrize(
    ("path", "value", "field"), UNRUNNABLE, ids=[f"{p}={str(v)[:20]}" for p, v, _ in UNRUNNABLE]
)
def test_configs_an_edge_box_cannot_run_are_refused_with_the_field(
    api: ApiProcess, path: str, value: Any, field: str
) -> None:
    _assert_refused(api, _with(path, value), field)


# -- attack 6: camera sources ------------------------------------------------------------------------------
REFUSED_SOURCES = [
    "file:///etc/passwd",
    "concat:/media/a.avi|/etc/passwd",
    "subfile,,start,0,end,1000,,:/etc/passwd",
    "gopher://10.0.0.5/",
    "http://127.0.0.1:8080/admin",
    "http://[::1]:8080/",
    "http://169.254.169.254/latest/meta-data/",
    "http://localhost:6379/",
    "rtsp://admin:hunter2@10.0.0.5:554/stream1",
    "../../etc/passwd",
    "media/../../etc/passwd",
    "rtsp://10.0.0.5/stream\r\nInjected: header",
]
ACCEPTED_SOURCES = [
    "rtsp://10.0.0.5:554/stream1",
    "rtsps://cam7.campus.example.edu/live",
    "https://cam8.campus.example.edu/video.mjpg",
    "http://10.20.0.9/axis-cgi/mjpg/video.cgi",
    "0",
    "pets09/vtest.avi",
    "",
]


@pytest.mark.parametrize("source", REFUSED_SOURCES)
def test_sources_that_read_files_reach_the_box_or_carry_credentials_are_refused(
    api: ApiProcess, source: str
) -> None:
    _assert_refused(api, _with("source", source), "source")


@pytest.mark.parametrize("source", ACCEPTED_SOURCES)
def test_camera_urls_device_indexes_and_media_files_are_accepted(api: ApiProcess, source: str) -> None:
    r = api.http.put(f"/api/v1/cameras/{CAM}/config", json=_with("source", source))
    assert r.status_code == 200, r.text
    assert r.json()["source"] == source


def test_credentials_go_by_the_name_of_a_secret_on_the_box(api: ApiProcess) -> None:
    doc = _with("source", "rtsp://10.0.0.5:554/stream1")
    doc["source_secret"] = "cam1_rtsp"
    r = api.http.put(f"/api/v1/cameras/{CAM}/config", json=doc)
    assert r.status_code == 200, r.text
    assert r.json()["source_secret"] == "cam1_rtsp"
    audit = api.http.get("/api/v1/audit", params={"camera_id": CAM}).json()
    assert "hunter2" not in str(audit)
    for bad in ("../etc/passwd", "a/b", "x" * 100):
        refused = {**doc, "source_secret": bad}
        _assert_refused(api, refused, "source_secret")
    _assert_refused(api, {**_with("source", "0"), "source_secret": "cam1_rtsp"}, "source_secret")


# -- attack 7: integers out of range -----------------------------------------------------------------------
def test_huge_revision_integers_are_422_naming_the_parameter(api: ApiProcess) -> None:
    base = f"/api/v1/cameras/{CAM}/config"
    for value in (HUGE, 2**64, -(2**63) - 1, 10**30):
        cases = [
            (api.http.get(f"{base}/diff", params={"from": value}), "query.from"),
            (api.http.get(f"{base}/diff", params={"from": 1, "to": value}), "query.to"),
            (api.http.get(f"{base}/revisions", params={"before": value}), "query.before"),
            (api.http.get(f"{base}/revisions", params={"limit": value}), "query.limit"),
            (api.http.get(f"{base}/revisions/{value}"), "path.revision"),
            (api.http.post(f"{base}/rollback", json={"revision": value}), "revision"),
            (api.http.put(base, params={"base_revision": value}, json=BASE), "query.base_revision"),
        ]
        for r, field in cases:
            assert r.status_code == 422, f"{field}={value}: {r.status_code} {r.text[:300]}"
            paths = [e["path"] for e in r.json()["errors"]]
            assert field in paths, (field, paths)


def _integer_parameters(schema: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    """(method, path, where, name) of every integer query or path parameter in the OpenAPI document."""
    out = []
    for path, item in schema["paths"].items():
        for method, op in item.items():
            for param in op.get("parameters", []):
                s = param.get("schema", {})
                types = {s.get("type")} | {a.get("type") for a in s.get("anyOf", [])}
                if "integer" in types:
                    out.append((method.upper(), path, param["in"], param["name"]))
    return out


def test_every_integer_parameter_of_the_api_refuses_values_out_of_range(api: ApiProcess) -> None:
    schema = api.http.get("/openapi.json").json()
    params = _integer_parameters(schema)
    assert len(params) >= 7, params
    for method, path, where, name in params:
        url = path.replace("{camera_id}", CAM)
        query: dict[str, Any] = {}
        for value in (HUGE, -(2**63) - 1):
            if where == "path":
                target = url.replace("{" + name + "}", str(value))
            else:
                target, query = url, {name: value}
            target = target.replace("{name}", "entrance")
            body = {"revision": 1} if method == "POST" else None
            r = api.http.request(method, target, params=query, json=body if method != "GET" else None)
            assert r.status_code == 422, (
                f"{method} {path} {where}.{name}={value}: {r.status_code} {r.text[:300]}"
            )
            paths = [e["path"] for e in r.json().get("errors", [])]
            assert f"{where}.{name}" in paths, (method, path, paths)
