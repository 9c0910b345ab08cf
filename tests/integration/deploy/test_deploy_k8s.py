"""The Kubernetes manifests (deploy/k8s), checked without a cluster or kubectl: every file parses, every
kustomization reference exists, every object another one names exists (ConfigMap keys, Secret keys, the
Deployments of HPAs, PDBs and Services), and each container's environment loads through its service's
settings class as the entry point would hand it over. reid and ingest scale on shared subscriptions."""

from __future__ import annotations

import importlib
import inspect
import os
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest
import yaml  # type: ignore[import-untyped, unused-ignore]
from campus_shared.runtime import ServiceSettings, load_settings, unknown_env_vars

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[3]
K8S = REPO / "deploy" / "k8s"
BASE = K8S / "base"
OVERLAY = K8S / "overlays" / "campus"
POD_NAME = "reid-5d8f7c9b4-x2k9q"
SCALED = {"reid": "CAMPUS_REID_SHARE_GROUP", "ingest": "CAMPUS_INGEST_SHARE_GROUP"}

Obj = dict[str, Any]


def load_yaml(path: Path) -> list[Obj]:
    docs = [doc for doc in yaml.safe_load_all(path.read_text()) if doc is not None]
    assert all(isinstance(doc, dict) for doc in docs), path
    return docs


def kustomization(folder: Path) -> Obj:
    docs = load_yaml(folder / "kustomization.yaml")
    assert len(docs) == 1
    return docs[0]


def build(folder: Path) -> dict[tuple[str, str], Obj]:
    """A tiny kustomize: resources (files and folders), then strategic-merge patches of ConfigMap data."""
    kust = kustomization(folder)
    objects: dict[tuple[str, str], Obj] = {}
    for ref in kust.get("resources", []):
        path = folder / ref
        assert path.exists(), f"{folder}: resource {ref} is missing"
        found = (
            build(path) if path.is_dir() else {(o["kind"], o["metadata"]["name"]): o for o in load_yaml(path)}
        )
        for key in found:
            assert key not in objects, f"{key} defined twice"
        objects.update(found)
    for patch in kust.get("patches", []):
        path = folder / patch["path"]
        assert path.is_file(), f"{folder}: patch {patch['path']} is missing"
        for doc in load_yaml(path):
            key = (doc["kind"], doc["metadata"]["name"])
            assert key in objects, f"patch {path.name} targets {key}, which no resource defines"
            if doc["kind"] == "ConfigMap":
                objects[key] = {
                    **objects[key],
                    "data": {**objects[key].get("data", {}), **doc.get("data", {})},
                }
    for gen in kust.get("secretGenerator", []):
        keys = [Path(f.split("=", 1)[-1]).name for f in gen.get("files", [])]
        objects[("Secret", gen["name"])] = {"kind": "Secret", "metadata": {"name": gen["name"]}, "keys": keys}
    for rep in kust.get("replicas", []):
        key = ("Deployment", rep["name"])
        assert key in objects, f"replicas for unknown {rep['name']}"
        objects[key]["spec"]["replicas"] = rep["count"]
    return objects


def deployments(objects: Mapping[tuple[str, str], Obj]) -> Iterator[Obj]:
    return (o for (kind, _), o in objects.items() if kind == "Deployment")


def settings_class(module: str) -> type[ServiceSettings]:
    mod = importlib.import_module(f"{module}.settings")
    classes = [
        obj
        for _, obj in inspect.getmembers(mod, inspect.isclass)
        if issubclass(obj, ServiceSettings) and obj is not ServiceSettings and obj.__module__ == mod.__name__
    ]
    assert len(classes) == 1
    return classes[0]


def container_env(container: Obj, objects: Mapping[tuple[str, str], Obj]) -> dict[str, str]:
    """The container's environment with references resolved (what the pod would see)."""
    env: dict[str, str] = {}
    for item in container.get("env", []):
        name = item["name"]
        if "value" in item:
            env[name] = str(item["value"])
            continue
        source = item["valueFrom"]
        if "configMapKeyRef" in source:
            ref = source["configMapKeyRef"]
            config_map = objects.get(("ConfigMap", ref["name"]))
            assert config_map is not None, f"{name}: no ConfigMap {ref['name']}"
            assert ref["key"] in config_map["data"], (
                f"{name}: ConfigMap {ref['name']} has no key {ref['key']}"
            )
            env[name] = str(config_map["data"][ref["key"]])
        elif "fieldRef" in source:
            assert source["fieldRef"]["fieldPath"] == "metadata.name", name
            env[name] = POD_NAME
        else:
            raise AssertionError(f"{name}: unexpected valueFrom {source}")
    return env


def test_every_manifest_parses() -> None:
    files = sorted(K8S.rglob("*.yaml"))
    assert len(files) >= 6
    for path in files:
        for doc in load_yaml(path):
            assert "kind" in doc, path
            assert "apiVersion" in doc, path


def test_overlay_secrets_are_never_committed() -> None:
    ignore = (OVERLAY / "secrets" / ".gitignore").read_text().split()
    assert "*" in ignore
    for gen in kustomization(OVERLAY)["secretGenerator"]:
        for file in gen["files"]:
            assert file.startswith("secrets/"), file


@pytest.mark.parametrize("folder", [BASE, OVERLAY], ids=["base", "overlay"])
def test_references_resolve(folder: Path) -> None:
    objects = build(folder)
    names = {name for _, name in objects}
    assert {"config-api", "reid", "ingest"} <= names
    for obj in deployments(objects):
        spec = obj["spec"]
        labels = spec["template"]["metadata"]["labels"]
        assert spec["selector"]["matchLabels"].items() <= labels.items(), obj["metadata"]["name"]
        pod = spec["template"]["spec"]
        volumes = {v["name"]: v for v in pod["volumes"]}
        for container in pod["containers"]:
            for mount in container.get("volumeMounts", []):
                assert mount["name"] in volumes, mount
            env = container_env(container, objects)
            secret_volume = volumes["secrets"]["secret"]
            mounted = {item["path"] for item in secret_volume["items"]}
            for key, value in env.items():
                if key.endswith(("_FROM_FILE", "TLS_CA_FILE")):
                    assert value.startswith("/run/secrets/"), key
                    assert value.removeprefix("/run/secrets/") in mounted, f"{key}: {value} is not mounted"
            secret = objects.get(("Secret", secret_volume["secretName"]))
            if folder == OVERLAY:
                assert secret is not None, f"the overlay generates no Secret {secret_volume['secretName']}"
                for item in secret_volume["items"]:
                    assert item["key"] in secret["keys"], f"Secret lacks {item['key']}"
    for (kind, name), obj in objects.items():
        if kind in ("HorizontalPodAutoscaler",):
            assert ("Deployment", obj["spec"]["scaleTargetRef"]["name"]) in objects, name
        if kind in ("PodDisruptionBudget", "Service"):
            selector = obj["spec"]["selector"].get("matchLabels", obj["spec"]["selector"])
            matches = [
                d
                for d in deployments(objects)
                if selector.items() <= d["spec"]["template"]["metadata"]["labels"].items()
            ]
            assert matches, f"{kind} {name} selects no pods"
            if kind == "Service":
                ports = {
                    p.get("name")
                    for c in matches[0]["spec"]["template"]["spec"]["containers"]
                    for p in c.get("ports", [])
                }
                for port in obj["spec"]["ports"]:
                    assert port["targetPort"] in ports, port


def test_containers_run_hardened_with_the_image_entry_point() -> None:
    for obj in deployments(build(OVERLAY)):
        pod = obj["spec"]["template"]["spec"]
        assert pod["securityContext"]["runAsNonRoot"] is True
        for container in pod["containers"]:
            assert container["image"] == "campustrack"
            assert container["securityContext"]["readOnlyRootFilesystem"] is True
            assert container["securityContext"]["capabilities"]["drop"] == ["ALL"]
            assert container["livenessProbe"]["exec"]["command"][:1] == ["campus-entrypoint"]
            assert "command" not in container, "keep the image's entry point (it reads the secret files)"


def test_environment_loads_through_the_settings_classes() -> None:
    for obj in deployments(build(OVERLAY)):
        for container in obj["spec"]["template"]["spec"]["containers"]:
            module = container["args"][2]
            cls = settings_class(module)
            env = {
                (k.removesuffix("_FROM_FILE") if k.endswith("_FROM_FILE") else k): (
                    "secret" if k.endswith("_FROM_FILE") else v
                )
                for k, v in container_env(container, build(OVERLAY)).items()
            }
            assert unknown_env_vars(cls, env) == [], module
            with pytest.MonkeyPatch.context() as mp:
                for key in list(os.environ):
                    if key.startswith("CAMPUS_"):
                        mp.delenv(key)
                for key, value in env.items():
                    mp.setenv(key, value)
                settings = load_settings(cls, env)
            assert settings.instance == POD_NAME
            assert settings.mqtt.tls_ca_file == "/run/secrets/mqtt_ca_cert"
            assert settings.mqtt.port == 8883


def test_reid_and_ingest_scale_out_on_shared_subscriptions() -> None:
    objects = build(OVERLAY)
    for name, share_var in SCALED.items():
        deployment = objects[("Deployment", name)]
        assert deployment["spec"]["replicas"] >= 2
        hpa = objects[("HorizontalPodAutoscaler", name)]
        assert hpa["spec"]["minReplicas"] >= 2
        assert hpa["spec"]["maxReplicas"] > hpa["spec"]["minReplicas"]
        env = container_env(deployment["spec"]["template"]["spec"]["containers"][0], objects)
        assert env[share_var] == name
        assert env[share_var.replace("SHARE_GROUP", "INSTANCE")] == POD_NAME  # unique per replica


def test_mqtt_client_ids_are_bound_to_their_users() -> None:
    """Every connection's client id is ``<its user>.<pod name>`` (the EMQX rule of ``mqtt_auth.py --emqx``),
    built by Kubernetes' dependent-variable expansion from a variable defined earlier in the same list, and
    the liveness probe logs in as the service's own health user, per replica."""
    for obj in deployments(build(OVERLAY)):
        for container in obj["spec"]["template"]["spec"]["containers"]:
            values: dict[str, str] = {}
            for item in container["env"]:
                for ref in re.findall(r"\$\(([A-Z0-9_]+)\)", str(item.get("value", ""))):
                    assert ref in values, f"{item['name']}: $({ref}) is not defined before it"
                values[item["name"]] = str(item.get("value", ""))
            prefix = next(k.removesuffix("INSTANCE") for k in values if k.endswith("_INSTANCE"))
            pairs = [("MQTT__USERNAME", "MQTT__CLIENT_ID"), ("CONSUMER_USERNAME", "CONSUMER_CLIENT_ID")]
            for user_key, id_key in pairs:
                if prefix + user_key in values:
                    user = values[prefix + user_key]
                    assert values[prefix + id_key] == f"{user}.$({prefix}INSTANCE)", id_key
            probe = container["livenessProbe"]["exec"]["command"]
            user = values[prefix + "MQTT__USERNAME"]
            assert probe[probe.index("--user") + 1] == f"health-{user}"
            assert probe[probe.index("--password-file") + 1] == f"/run/secrets/mqtt_password_health-{user}"
            assert "--per-replica" in probe
            mounted = {
                i["path"] for v in obj["spec"]["template"]["spec"]["volumes"] if "secret" in v
                for i in v["secret"]["items"]
            }  # fmt: skip
            assert f"mqtt_password_health-{user}" in mounted
