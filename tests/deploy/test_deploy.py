"""deploy/ and docker-compose.yml: the files parse and agree with each other, and each container's
entrypoint + command runs as a plain process (Docker engines do not run here).

The process test starts what compose would start — a Ray head (``ray start --block --head``),
a Ray worker joining it and the controller (``graspgrid serve``) — with the compose file's
own commands and environment, only host names mapped to loopback addresses (127.0.0.4 and .5: ``ray start
--address`` joins no node on 127.0.0.1 in Ray's single-machine mode, so these nodes listen on every interface, as
a compose node does on its network, fenced by the token authentication the compose file turns on), ports to free
ones and volumes to temporary directories; Ray token authentication on, as in compose. It
runs the containers' healthcheck commands, a job over HTTP, and stops every process by PID.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from tests.ray_helpers import PROJECT_ROOT, VENV_BIN, free_port, stop_pid, wait_http

COMPOSE = PROJECT_ROOT / "docker-compose.yml"
K8S = PROJECT_ROOT / "deploy" / "k8s"
SECRET_RE = re.compile(r"^\$\{[A-Z_]+:\?[^}]+\}$")


def compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def dockerfile(name: str) -> dict:
    text = (PROJECT_ROOT / "deploy" / name).read_text()
    out: dict = {"COPY": [], "text": text}
    for line in text.splitlines():
        m = re.match(r"^(ENTRYPOINT|CMD|EXPOSE|COPY|FROM)\s+(.*)$", line)
        if m:
            key, val = m.groups()
            if key == "COPY":
                out["COPY"].append(val.split()[:-1])
            elif key in ("ENTRYPOINT", "CMD"):
                out[key] = json.loads(val)
            else:
                out[key] = val.strip()
    return out


def k8s_docs() -> dict:
    docs = {}
    for f in sorted(K8S.glob("*.yaml")):
        for d in yaml.safe_load_all(f.read_text()):
            docs[(d["kind"], d.get("metadata", {}).get("name"))] = d
    return docs


def test_compose_topology_ports_and_secrets():
    c = compose()
    svcs = c["services"]
    assert set(svcs) == {"ray-head", "ray-worker-1", "ray-worker-2", "controller"}
    published = {name for name, s in svcs.items() if s.get("ports")}
    assert published == {"controller"}
    assert svcs["controller"]["ports"] == ["${GRASPGRID_PORT:-8000}:8000"]
    for name, s in svcs.items():
        assert "healthcheck" in s and s["healthcheck"]["test"][0] == "CMD", name
        assert "expose" not in s and "network_mode" not in s, name
        for k, v in s["environment"].items():
            if re.search(r"TOKEN|SECRET|PASSWORD", k):
                assert SECRET_RE.match(str(v)), (name, k, v)  # required, never defaulted or baked in
    head_port = next(a.split("=")[1] for a in svcs["ray-head"]["command"] if a.startswith("--port="))
    assert "--include-dashboard=false" in svcs["ray-head"]["command"]
    for w in ("ray-worker-1", "ray-worker-2"):
        assert f"--address=ray-head:{head_port}" in svcs[w]["command"]
        assert svcs[w]["depends_on"]["ray-head"]["condition"] == "service_healthy"
    assert svcs["controller"]["environment"]["RAY_ADDRESS"] == f"ray-head:{head_port}"
    stores = {s["environment"]["GRASPGRID_STORE"] for s in svcs.values()}
    assert stores == {"/data/results"}  # workers write where the controller reads
    assert all("results:/data/results" in s["volumes"] for s in svcs.values())
    assert c["networks"]["internal"]["internal"] is True
    assert set(svcs["ray-head"]["networks"]) == {"internal"}


def test_dockerfiles_match_compose_and_k8s():
    ctl, node = dockerfile("controller.Dockerfile"), dockerfile("ray-node.Dockerfile")
    for df in (ctl, node):
        assert df["FROM"].startswith("python:3.11")
        for srcs in df["COPY"]:
            for src in srcs:
                assert (PROJECT_ROOT / src).exists(), src
    svcs = compose()["services"]
    assert svcs["controller"]["build"]["dockerfile"] == "deploy/controller.Dockerfile"
    assert svcs["ray-head"]["build"]["dockerfile"] == "deploy/ray-node.Dockerfile"
    assert ctl["ENTRYPOINT"] == ["graspgrid", "serve"] and ctl["EXPOSE"] == "8000"
    assert node["ENTRYPOINT"] == ["ray", "start", "--block"]
    docs = k8s_docs()
    dep = docs[("Deployment", "graspgrid-controller")]
    pod = dep["spec"]["template"]
    container = pod["spec"]["containers"][0]
    assert container["image"] == svcs["controller"]["image"]
    assert container["args"] == svcs["controller"]["command"]
    assert container["ports"][0]["containerPort"] == int(ctl["EXPOSE"])
    assert dep["spec"]["replicas"] == 1 and dep["spec"]["strategy"]["type"] == "Recreate"
    svc = docs[("Service", "graspgrid-controller")]
    assert svc["spec"]["selector"] == pod["metadata"]["labels"] == dep["spec"]["selector"]["matchLabels"]
    assert svc["spec"]["ports"][0]["targetPort"] == container["ports"][0]["name"]
    env = {e["name"]: e for e in container["env"]}
    assert "secretKeyRef" in env["GRASPGRID_TOKEN"]["valueFrom"] and "secretKeyRef" in env["RAY_AUTH_TOKEN"]["valueFrom"]
    rc = docs[("RayCluster", "graspgrid")]
    assert rc["apiVersion"] == "ray.io/v1"
    assert env["RAY_ADDRESS"]["value"] == f"{rc['metadata']['name']}-head-svc:6379"  # KubeRay's head service
    import ray

    assert rc["spec"]["rayVersion"] == ray.__version__
    assert rc["spec"]["headGroupSpec"]["template"]["spec"]["containers"][0]["image"] == svcs["ray-head"]["image"]
    wg = rc["spec"]["workerGroupSpecs"][0]
    assert wg["replicas"] >= 2 and wg["template"]["spec"]["containers"][0]["image"] == svcs["ray-worker-1"]["image"]
    claims = {v["persistentVolumeClaim"]["claimName"] for v in pod["spec"]["volumes"]}
    assert claims <= {name for kind, name in docs if kind == "PersistentVolumeClaim"}
    # the Ray pods accept connections only from each other and from the controller's pods
    pol = docs[("NetworkPolicy", "graspgrid-ray")]["spec"]
    assert pol["podSelector"]["matchLabels"] == {"ray.io/cluster": rc["metadata"]["name"]} and pol["policyTypes"] == ["Ingress"]
    sources = [f["podSelector"]["matchLabels"] for rule in pol["ingress"] for f in rule["from"]]
    assert sources == [{"ray.io/cluster": rc["metadata"]["name"]}, pod["metadata"]["labels"]]
    kust = yaml.safe_load((K8S / "kustomization.yaml").read_text())
    assert set(kust["resources"]) == {p.name for p in K8S.glob("*.yaml")} - {"kustomization.yaml"}


def _tree(pid: int) -> list[int]:
    out = [pid]
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            for c in (task / "children").read_text().split():
                out += _tree(int(c))
        except OSError:
            pass
    return out


def _argv(image: str, command: list[str], subs: dict[str, str]) -> list[str]:
    entry = dockerfile(image)["ENTRYPOINT"]
    argv = [str(VENV_BIN / entry[0]), *entry[1:], *command]
    for a, b in subs.items():
        argv = [x.replace(a, b) for x in argv]
    return argv


def _env(service: dict, values: dict[str, str], subs: dict[str, str]) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("GRASPGRID_", "RAY_"))}
    for k, v in service["environment"].items():
        v = str(v)
        m = re.match(r"^\$\{([A-Z_]+):\?", v)
        v = values[m.group(1)] if m else v
        for a, b in subs.items():
            v = v.replace(a, b)
        env[k] = v
    return env


@pytest.mark.slow  # two minutes: a Ray head, a worker node and the controller started as the containers would
def test_entrypoints_run_as_plain_processes(tmp_path):
    svcs = compose()["services"]
    gcs, port = free_port(), free_port()
    subs = {
        "ray-head:6379": f"127.0.0.4:{gcs}",
        "--port=6379": f"--port={gcs}",
        "/data/results": str(tmp_path / "results"),
        "/data/ledger": str(tmp_path / "ledger"),
        "0.0.0.0": "127.0.0.1",
        "8000": str(port),
    }
    values = {"RAY_AUTH_TOKEN": secrets.token_hex(32), "GRASPGRID_TOKEN": secrets.token_hex(16)}
    procs, trees = [], []
    logs = tmp_path / "logs"
    logs.mkdir()

    def start(name, argv, env):
        p = subprocess.Popen(argv, env=env, cwd=tmp_path, stdout=open(logs / f"{name}.log", "wb"), stderr=subprocess.STDOUT)
        procs.append(p)
        return p

    try:
        head = svcs["ray-head"]
        start("head", _argv("ray-node.Dockerfile", head["command"], subs) + ["--node-ip-address=127.0.0.4"], _env(head, values, subs))
        hc = list(head["healthcheck"]["test"][1:])
        hc_argv = [str(VENV_BIN / hc[0]), *[x.replace("ray-head:6379", f"127.0.0.4:{gcs}") for x in hc[1:]]]
        deadline = time.monotonic() + 90
        while subprocess.run(hc_argv, env=_env(head, values, subs), capture_output=True).returncode != 0:
            assert time.monotonic() < deadline, (logs / "head.log").read_text()[-3000:]
            time.sleep(1)
        w = svcs["ray-worker-1"]
        start("worker", _argv("ray-node.Dockerfile", w["command"], subs) + ["--node-ip-address=127.0.0.5"], _env(w, values, subs))
        ctl = svcs["controller"]
        cp = start("controller", _argv("controller.Dockerfile", ctl["command"], subs), _env(ctl, values, subs))
        wait_http(f"http://127.0.0.1:{port}/readyz", 120, cp)
        hc = ctl["healthcheck"]["test"][1:]
        r = subprocess.run([sys.executable, *[x.replace("8000", str(port)) for x in hc[1:]]], timeout=30)
        assert r.returncode == 0

        import httpx
        import trimesh

        h = {"Authorization": f"Bearer {values['GRASPGRID_TOKEN']}"}
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", headers=h, timeout=60) as api:
            ply = trimesh.exchange.ply.export_ply(trimesh.creation.box(extents=(0.05, 0.05, 0.1)), encoding="binary")
            oid = api.post("/v1/objects", params={"format": "ply"}, content=ply).json()["object_id"]
            job = api.post(
                "/v1/jobs", json={"object_id": oid, "grid": {"step": 0.02, "so3_level": 0}, "chunk_size": 4096, "simulate": False}
            ).json()
            deadline = time.monotonic() + 120
            while (j := api.get(f"/v1/jobs/{job['job_id']}").json())["state"] in ("queued", "running"):
                assert time.monotonic() < deadline
                time.sleep(0.3)
            assert j["state"] == "succeeded", j  # chunks ran on the worker node (the head has 0 CPUs)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                trees.append(_tree(p.pid))
            stop_pid(p, signal.SIGTERM, timeout=40)
        time.sleep(1)
        for tree in trees:  # anything a stopped process left behind, by PID
            for pid in tree:
                try:
                    if Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z":
                        os.kill(pid, signal.SIGKILL)
                except (OSError, ProcessLookupError):
                    pass
