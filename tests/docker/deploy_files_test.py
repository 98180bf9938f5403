#!/usr/bin/python3
"""Checks the deployment files of docker/ without Docker or Kubernetes (neither is on the
machines that run the tests): the service image's Dockerfile, docker/facerelayd.conf,
docker/compose.yaml and the manifests of docker/k8s/ are parsed (YAML by yaml.safe_load_all)
and checked against one another, against the repository and against the built binaries:

  - every facerelayd flag they use (compose's commands, the StatefulSet's args, the image's
    ENTRYPOINT, the config file's keys) is one `facerelayd --help` lists;
  - the ports agree: the config file's, the Dockerfile's EXPOSE, compose's published ports,
    the probes, the containerPorts and the Services' ports and targetPorts;
  - the health check and the probes GET /metrics on the metrics port;
  - the state directory is the image's VOLUME, compose's and the StatefulSet's mount;
  - the Dockerfile's COPY sources exist (in the repository, or are built by its build stage);
  - the runtime stage installs the Debian package of every shared library the binaries need;
  - each manifest has apiVersion, kind and metadata.name; every Service's selector matches
    the pod labels of a StatefulSet, and its targetPorts are ports of those pods;
  - compose's services, volumes, dependencies and hosts exist; the flags its replay gives
    facerelay-rig and facerelay-replay are theirs (their usage text);
  - facerelayd starts on the config file (bind address, ports and folders overridden by
    flags: 127.0.0.1, ephemeral ports, a temporary state directory) and docker/healthcheck.sh
    finds it healthy, then unhealthy once it is stopped.

  deploy_files_test.py REPOSITORY FACERELAYD FACERELAY_RIG FACERELAY_REPLAY [OTHER_BINARY...]

Prints every failure and exits 1 if there is one, 0 otherwise.
"""

import json
import os
import re
import shlex
import subprocess
import sys
import tempfile

import yaml

SERVICE_IMAGE = "facerelay:latest"
METRICS_PATH = "/metrics"


class Checks:
    def __init__(self):
        self.failures = []
        self.count = 0

    def expect(self, condition, message):
        self.count += 1
        if not condition:
            self.failures.append(message)
        return condition


def read(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


def help_flags(facerelayd):
    usage = subprocess.run([facerelayd, "--help"], capture_output=True, text=True, timeout=30,
                           check=True).stdout
    return set(re.findall(r"^\s+(--[a-z0-9][a-z0-9-]*)", usage, re.MULTILINE))


def check_flags(checks, known, args, where):
    """args: a facerelayd argument list; every --flag in it must be one --help lists."""
    flags = [a.split("=", 1)[0] for a in args if a.startswith("--")]
    for flag in flags:
        checks.expect(flag in known,
                      f"{where}: facerelayd has no flag {flag} (see facerelayd --help)")
    return flags


def flag_value(args, flag):
    for i, a in enumerate(args):
        if a == flag and i + 1 < len(args):
            return args[i + 1]
        if a.startswith(flag + "="):
            return a.split("=", 1)[1]
    return None


def parse_conf(text):
    values = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            key, _, value = line.partition("=")
            values[key.strip()] = value.strip()
    return values


def dockerfile_instructions(text):
    """(stage index, INSTRUCTION, arguments) of each instruction, continuations joined."""
    joined = re.sub(r"\\\n", " ", text)
    result = []
    stage = -1
    for line in joined.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        word, _, rest = line.partition(" ")
        word = word.upper()
        if word == "FROM":
            stage += 1
        result.append((stage, word, rest.strip()))
    return result


def exec_form(arguments):
    return json.loads(arguments) if arguments.startswith("[") else shlex.split(arguments)


def package_of_library(library_path):
    out = subprocess.run(["dpkg-query", "-S", os.path.realpath(library_path)],
                         capture_output=True, text=True)
    if out.returncode != 0:
        out = subprocess.run(["dpkg-query", "-S", library_path], capture_output=True, text=True)
    if out.returncode != 0:
        return None
    return out.stdout.split(":", 1)[0].strip()


def needed_packages(binary):
    """The Debian packages of the shared libraries binary links directly (DT_NEEDED)."""
    dynamic = subprocess.run(["objdump", "-p", binary], capture_output=True, text=True,
                             check=True).stdout
    needed = re.findall(r"^\s+NEEDED\s+(\S+)", dynamic, re.MULTILINE)
    resolved = {}
    for line in subprocess.run(["ldd", binary], capture_output=True, text=True,
                               check=True).stdout.splitlines():
        m = re.match(r"\s*(\S+) => (/\S+)", line)
        if m:
            resolved[m.group(1)] = m.group(2)
    return {so: package_of_library(resolved[so]) if so in resolved else None for so in needed}


def check_dockerfile(checks, repo, conf, binaries):
    """Returns what the compose and manifest checks need from the service image."""
    path = os.path.join(repo, "docker", "service.Dockerfile")
    instructions = dockerfile_instructions(read(path))
    stages = max(s for s, _, _ in instructions) + 1
    checks.expect(stages == 2, f"service.Dockerfile: {stages} stages, expected build and runtime")
    froms = [a for _, w, a in instructions if w == "FROM"]
    checks.expect(froms[:1] == ["debian:12 AS build"], f"service.Dockerfile: build stage {froms}")
    checks.expect(froms[1:2] == ["debian:12-slim"], f"service.Dockerfile: runtime stage {froms}")
    build_workdir = next(a for s, w, a in instructions if s == 0 and w == "WORKDIR")
    runs = [a for s, w, a in instructions if s == 0 and w == "RUN"]
    setup = [shlex.split(r) for r in runs if "scripts/setup.sh" in r]
    targets = set(setup[0][2:]) if setup else set()
    checks.expect(targets, "service.Dockerfile: the build stage runs no scripts/setup.sh TARGET...")

    image = {"copies": {}, "exposed": set()}
    for stage, word, arguments in instructions:
        if word == "COPY":
            parts = shlex.split(arguments)
            from_stage = [p for p in parts if p.startswith("--from=")]
            parts = [p for p in parts if not p.startswith("--")]
            sources, destination = parts[:-1], parts[-1]
            for source in sources:
                if from_stage:
                    relative = os.path.relpath(source, build_workdir)
                    if relative.startswith("build/"):
                        checks.expect(os.path.basename(relative) in targets,
                                      f"service.Dockerfile: COPY {source}: "
                                      f"not a target setup.sh builds ({sorted(targets)})")
                    elif relative == "clients/viewer/dist":
                        checks.expect(os.path.isfile(os.path.join(repo, "clients/viewer/index.html")),
                                      "service.Dockerfile: no viewer to build")
                    else:
                        checks.expect(os.path.exists(os.path.join(repo, relative)),
                                      f"service.Dockerfile: COPY {source}: no {relative} in the repository")
                else:
                    checks.expect(os.path.exists(os.path.join(repo, source)),
                                  f"service.Dockerfile: COPY {source}: not in the repository")
                image["copies"][source if not from_stage else os.path.relpath(source, build_workdir)] = destination
        if stage == 1 and word == "EXPOSE":
            image["exposed"] |= set(arguments.split())
        if stage == 1 and word == "VOLUME":
            image["volume"] = exec_form(arguments)
        if stage == 1 and word == "USER":
            image["user"] = arguments
        if stage == 1 and word == "ENTRYPOINT":
            image["entrypoint"] = exec_form(arguments)
        if stage == 1 and word == "HEALTHCHECK":
            image["healthcheck"] = exec_form(arguments.split(" CMD ", 1)[1]) if " CMD " in arguments else None
        if stage == 1 and word == "RUN" and "apt-get install" in arguments:
            image["packages"] = {w for w in arguments.split("apt-get install", 1)[1].split("&&")[0].split()
                                 if not w.startswith("-")}

    checks.expect(image.get("user") not in (None, "root", "0"), "service.Dockerfile: runs as root")
    ports = {"udp": conf.get("udp_port"), "tcp": conf.get("tcp_port"), "metrics": conf.get("metrics_port")}
    expected_expose = {f"{ports['udp']}/udp", f"{ports['tcp']}/tcp", f"{ports['metrics']}/tcp"}
    checks.expect(image["exposed"] == expected_expose,
                  f"service.Dockerfile: EXPOSE {sorted(image['exposed'])}, the config's ports are {sorted(expected_expose)}")
    checks.expect(image.get("volume") == [conf.get("state_directory")],
                  f"service.Dockerfile: VOLUME {image.get('volume')}, state_directory {conf.get('state_directory')}")
    checks.expect(image["copies"].get("clients/viewer/dist") == conf.get("viewer_directory"),
                  "service.Dockerfile: the viewer is not copied to the config's viewer_directory")
    checks.expect(image["copies"].get("docker/healthcheck.sh") is not None,
                  "service.Dockerfile: docker/healthcheck.sh is not in the image")

    entrypoint = image.get("entrypoint") or []
    checks.expect(entrypoint[:1] == [image["copies"].get("build/server/facerelayd")],
                  f"service.Dockerfile: ENTRYPOINT {entrypoint} does not run the copied facerelayd")
    image["entry_args"] = entrypoint[1:]
    image["config_path"] = flag_value(entrypoint, "--config")
    checks.expect(image["config_path"] == image["copies"].get("docker/facerelayd.conf"),
                  f"service.Dockerfile: --config {image['config_path']} is not where docker/facerelayd.conf is copied")

    health = image.get("healthcheck") or []
    checks.expect(health[:1] == [image["copies"].get("docker/healthcheck.sh")] and health[1:2] == [ports["metrics"]],
                  f"service.Dockerfile: HEALTHCHECK {health}: not the health check on port {ports['metrics']}")
    checks.expect(f"GET {METRICS_PATH} " in read(os.path.join(repo, "docker", "healthcheck.sh")),
                  f"docker/healthcheck.sh does not GET {METRICS_PATH}")

    packages = image.get("packages", set())
    for binary in binaries:
        for so, package in needed_packages(binary).items():
            checks.expect(package is not None and (package in packages or package == "libc6"),
                          f"service.Dockerfile: {os.path.basename(binary)} needs {so} "
                          f"(Debian package {package}), not in the runtime stage's apt-get install")
    return image


def check_conf(checks, repo, known):
    text = read(os.path.join(repo, "docker", "facerelayd.conf"))
    conf = parse_conf(text)
    for key in conf:
        flag = "--" + key.replace("_", "-")
        checks.expect(flag in known, f"facerelayd.conf: key {key}: facerelayd has no flag {flag}")
    for key in ("udp_port", "tcp_port", "metrics_port", "state_directory", "viewer_directory"):
        checks.expect(key in conf, f"facerelayd.conf: no {key}")
    checks.expect(conf.get("bind_address") == "0.0.0.0",
                  "facerelayd.conf: bind_address must be 0.0.0.0 inside a container")
    for key in ("udp_port", "tcp_port", "metrics_port"):
        checks.expect(conf.get(key, "").isdigit() and 0 < int(conf[key]) < 65536,
                      f"facerelayd.conf: {key} '{conf.get(key)}' is no fixed port")
    return text, conf


def host_port(text):
    host, _, port = text.rpartition(":")
    return host, port


def published_ports(service):
    result = set()
    for entry in service.get("ports", []):
        spec, _, protocol = str(entry).partition("/")
        result.add(f"{spec.rsplit(':', 1)[-1]}/{protocol or 'tcp'}")
    return result


def usage_text(binary, *args):
    """A tool's usage (its --help, or what it prints for an unknown option), both streams."""
    out = subprocess.run([binary, *args, "--help"], capture_output=True, text=True, timeout=30)
    return out.stdout + out.stderr


def check_tool_flags(checks, usage, command, where):
    """command: a tool's argument list; each --flag must appear in the tool's usage."""
    for flag in (a for a in command if a.startswith("--")):
        checks.expect(re.search(re.escape(flag) + r"(?![\w-])", usage) is not None,
                      f"{where}: no {flag} in its usage")


def check_compose(checks, repo, known, conf, image, tools):
    compose = yaml.safe_load(read(os.path.join(repo, "docker", "compose.yaml")))
    services = compose.get("services", {})
    volumes = set((compose.get("volumes") or {}).keys())
    nodes = {n: s for n, s in services.items()
             if s.get("image") == SERVICE_IMAGE and "entrypoint" not in s}
    checks.expect(len(nodes) >= 2, f"compose.yaml: {len(nodes)} facerelayd nodes, expected two")
    checks.expect("nats" in services, "compose.yaml: no nats service")
    nats_exposed = set()
    for name, service in services.items():
        build = service.get("build")
        if build:
            dockerfile = os.path.normpath(os.path.join(repo, "docker", build["context"], build["dockerfile"]))
            checks.expect(os.path.isfile(dockerfile), f"compose.yaml: {name}: no {build['dockerfile']}")
            if name == "nats" and os.path.isfile(dockerfile):
                instructions = dockerfile_instructions(read(dockerfile))
                nats_exposed = {a for _, w, args in instructions
                                if w == "EXPOSE" for a in args.split()}
                nats_cmd = " ".join(args for _, w, args in instructions if w == "CMD")
                # The cluster's buckets (--nats-node) need JetStream.
                checks.expect("--jetstream" in str(service.get("command", "")) + nats_cmd,
                              "compose.yaml: nats runs without --jetstream")
        for dependency, condition in (service.get("depends_on") or {}).items():
            checks.expect(dependency in services, f"compose.yaml: {name} depends on no service {dependency}")
            if condition.get("condition") == "service_healthy" and dependency in services:
                target = services[dependency]
                checks.expect(not (target.get("healthcheck") or {}).get("disable"),
                              f"compose.yaml: {name} waits for {dependency} healthy, which has no health check")
        for volume in service.get("volumes", []):
            source = volume.split(":", 1)[0]
            checks.expect(source in volumes, f"compose.yaml: {name}: volume {source} is not declared")
        if name == "nats":
            for port in published_ports(service):
                checks.expect(port in nats_exposed, f"compose.yaml: nats publishes {port}, not EXPOSEd")

    state_volumes = []
    token_paths = set()
    node_names = []
    for name, service in nodes.items():
        args = [str(a) for a in service.get("command", [])]
        check_flags(checks, known, image["entry_args"] + args, f"compose.yaml: {name}")
        for port in published_ports(service):
            checks.expect(port in image["exposed"],
                          f"compose.yaml: {name} publishes {port}, the image EXPOSEs {sorted(image['exposed'])}")
        checks.expect(len(published_ports(service)) == len(image["exposed"]),
                      f"compose.yaml: {name} does not publish every port")
        mounts = {v.split(":")[1]: v.split(":")[0] for v in service.get("volumes", [])}
        state_volumes.append(mounts.get(conf["state_directory"]))
        checks.expect(conf["state_directory"] in mounts,
                      f"compose.yaml: {name}: no volume on the state directory {conf['state_directory']}")
        nats = flag_value(args, "--nats")
        if nats:
            host, port = host_port(nats.split("://", 1)[-1])
            checks.expect(host in services and f"{port}/tcp" in nats_exposed,
                          f"compose.yaml: {name}: --nats {nats} is no nats service port")
        node_name = flag_value(args, "--nats-node")
        checks.expect(node_name is not None and nats is not None,
                      f"compose.yaml: {name}: no --nats-node (the nodes are one cluster)")
        node_names.append(node_name)
        token = flag_value(args, "--control-token-file")
        if token:
            token_paths.add(token)
            checks.expect(os.path.dirname(token) in mounts, f"compose.yaml: {name}: {token} is on no volume")
    checks.expect(len(set(state_volumes)) == len(state_volumes),
                  f"compose.yaml: the nodes share a state volume: {state_volumes}")
    checks.expect(len(set(node_names)) == len(node_names),
                  f"compose.yaml: two nodes share a --nats-node name: {node_names}")

    replays = {n: s for n, s in services.items() if "facerelay-replay" in " ".join(s.get("entrypoint") or [])}
    checks.expect(len(replays) >= 1, "compose.yaml: no facerelay-replay")
    for name, service in replays.items():
        script = service["entrypoint"][-1].replace("$$", "$")
        environment = service.get("environment") or {}
        for variable, value in environment.items():
            script = script.replace("$" + variable, str(value))
        replay = shlex.split(script.split("facerelay-replay", 1)[1].split(";")[0])
        check_tool_flags(checks, tools["replay"], replay, f"compose.yaml: {name}: facerelay-replay")
        if "facerelay-rig build" in script:
            rig_build = shlex.split(script.split("facerelay-rig build", 1)[1].split(";")[0])
            check_tool_flags(checks, tools["rig"], rig_build, f"compose.yaml: {name}: facerelay-rig build")
        node, udp = host_port(flag_value(replay, "--udp") or "")
        control_host, control = host_port(flag_value(replay, "--control") or "")
        checks.expect(node in nodes and control_host == node,
                      f"compose.yaml: {name} streams to {node}, controls {control_host}: not a node")
        checks.expect(udp == conf["udp_port"] and control == conf["tcp_port"],
                      f"compose.yaml: {name}: ports {udp}/{control}, the config's {conf['udp_port']}/{conf['tcp_port']}")
        checks.expect(flag_value(replay, "--control-token-file") in token_paths,
                      f"compose.yaml: {name} sends no token the nodes read")
        if node in nodes:
            checks.expect(service.get("depends_on", {}).get(node, {}).get("condition") == "service_healthy",
                          f"compose.yaml: {name} does not wait for {node}")
        data = image["copies"].get("data")
        for path in re.findall(r"(?<![\w$])(/[\w./-]+)", script):
            if data and path.startswith(data + "/"):
                checks.expect(os.path.exists(os.path.join(repo, "data", path[len(data) + 1:])),
                              f"compose.yaml: {name}: {path} is not in the image's data")
        kit = re.search(r"kit=(\S+);", script)
        rig = environment.get("RIG")
        if kit and rig and data:
            identity = os.path.join(repo, "data", kit.group(1)[len(data) + 1:], "identities", rig + ".obj")
            checks.expect(os.path.isfile(identity), f"compose.yaml: {name}: the kit has no identity {rig}")
    return compose


def check_manifests(checks, repo, known, conf, conf_text, image):
    directory = os.path.join(repo, "docker", "k8s")
    documents = []
    files = sorted(f for f in os.listdir(directory) if f.endswith(".yaml"))
    for file in files:
        for document in yaml.safe_load_all(read(os.path.join(directory, file))):
            if document is not None:
                documents.append((file, document))
    for file, d in documents:
        checks.expect(d.get("apiVersion") and d.get("kind") and (d.get("metadata") or {}).get("name"),
                      f"k8s/{file}: a document without apiVersion, kind or metadata.name")
    kinds = {}
    for file, d in documents:
        kinds.setdefault(d.get("kind"), []).append(d)
    kustomizations = kinds.get("Kustomization", [])
    for k in kustomizations:
        listed = set(k.get("resources", []))
        others = {f for f in files if f != "kustomization.yaml"}
        checks.expect(listed == others, f"k8s/kustomization.yaml: resources {sorted(listed)}, files {sorted(others)}")

    def named(kind):
        return {d["metadata"]["name"]: d for d in kinds.get(kind, [])
                if (d.get("metadata") or {}).get("name")}

    services = named("Service")
    configmaps = named("ConfigMap")
    statefulsets = named("StatefulSet")
    checks.expect("nats" in statefulsets and "nats" in services, "k8s: no nats StatefulSet and Service")

    def pod_ports(statefulset):
        return {p["name"]: p for c in statefulset["spec"]["template"]["spec"]["containers"]
                for p in c.get("ports", [])}

    for name, s in statefulsets.items():
        labels = s["spec"]["template"]["metadata"].get("labels", {})
        selector = s["spec"]["selector"].get("matchLabels", {})
        checks.expect(selector and selector.items() <= labels.items(),
                      f"k8s: StatefulSet {name}: selector {selector} does not match its pods {labels}")
        governing = services.get(s["spec"].get("serviceName"))
        checks.expect(governing is not None and governing["spec"].get("clusterIP") == "None",
                      f"k8s: StatefulSet {name}: serviceName {s['spec'].get('serviceName')} is no headless Service")
    for name, service in services.items():
        selector = service["spec"].get("selector", {})
        matched = [s for s in statefulsets.values()
                   if selector and selector.items() <= s["spec"]["template"]["metadata"].get("labels", {}).items()]
        checks.expect(matched, f"k8s: Service {name}: selector {selector} matches no StatefulSet's pods")
        for s in matched:
            ports = pod_ports(s)
            for port in service["spec"].get("ports", []):
                target = ports.get(port.get("targetPort"))
                checks.expect(target is not None and target.get("protocol", "TCP") == port.get("protocol", "TCP"),
                              f"k8s: Service {name} port {port.get('name')}: targetPort {port.get('targetPort')} "
                              f"is no {port.get('protocol', 'TCP')} port of {s['metadata']['name']}")
                if target is not None and isinstance(port.get("port"), int):
                    checks.expect(port["port"] == target["containerPort"],
                                  f"k8s: Service {name} port {port['name']}: {port['port']} != containerPort {target['containerPort']}")

    nodes = [s for s in statefulsets.values()
             if any(c.get("image") == SERVICE_IMAGE for c in s["spec"]["template"]["spec"]["containers"])]
    checks.expect(len(nodes) == 1, "k8s: no StatefulSet of facerelayd nodes")
    expected = {"udp": (int(conf["udp_port"]), "UDP"), "control": (int(conf["tcp_port"]), "TCP"),
                "http": (int(conf["metrics_port"]), "TCP")}
    for s in nodes:
        pod = s["spec"]["template"]["spec"]
        container = next(c for c in pod["containers"] if c.get("image") == SERVICE_IMAGE)
        args = [str(a) for a in container.get("args", [])]
        checks.expect("command" not in container, "k8s: the node replaces the image's entrypoint")
        check_flags(checks, known, image["entry_args"] + args, "k8s: StatefulSet args")
        ports = pod_ports(s)
        for port_name, (number, protocol) in expected.items():
            got = ports.get(port_name, {})
            checks.expect((got.get("containerPort"), got.get("protocol", "TCP")) == (number, protocol),
                          f"k8s: containerPort {port_name} {got}, the config's {number}/{protocol}")
        for probe in ("readinessProbe", "livenessProbe"):
            http = (container.get(probe) or {}).get("httpGet") or {}
            port = ports.get(http.get("port"), {}).get("containerPort", http.get("port"))
            checks.expect(http.get("path") == METRICS_PATH and port == int(conf["metrics_port"]),
                          f"k8s: {probe} GET {http.get('path')} on {http.get('port')}: not {METRICS_PATH} on the metrics port")
        mounts = {m["name"]: m["mountPath"] for m in container.get("volumeMounts", [])}
        claims = [t["metadata"]["name"] for t in s["spec"].get("volumeClaimTemplates", [])]
        checks.expect(any(mounts.get(c) == conf["state_directory"] for c in claims),
                      f"k8s: no volumeClaimTemplate mounted at the state directory {conf['state_directory']}")
        volumes = {v["name"]: v for v in pod.get("volumes", [])}
        config_dir, config_file = os.path.split(image["config_path"])
        config_volume = next((n for n, p in mounts.items() if p == config_dir), None)
        configmap_name = ((volumes.get(config_volume) or {}).get("configMap") or {}).get("name")
        configmap = configmaps.get(configmap_name)
        checks.expect(configmap is not None and configmap.get("data", {}).get(config_file) == conf_text,
                      f"k8s: the ConfigMap mounted at {config_dir} does not hold docker/facerelayd.conf as {config_file}")
        token = flag_value(args, "--control-token-file")
        if token:
            token_dir, token_file = os.path.split(token)
            token_volume = next((n for n, p in mounts.items() if p == token_dir), None)
            secret = (volumes.get(token_volume) or {}).get("secret") or {}
            checks.expect(token_file in [i.get("path") for i in secret.get("items", [])],
                          f"k8s: --control-token-file {token} is in no mounted Secret")
        nats = flag_value(args, "--nats")
        if nats:
            host, port = host_port(nats.split("://", 1)[-1])
            checks.expect(host in services and int(port) in [p["port"] for p in services[host]["spec"]["ports"]],
                          f"k8s: --nats {nats} is no Service port")
        # One cluster: each pod names itself by its own name (the downward API).
        node_name = flag_value(args, "--nats-node") or ""
        env = {e["name"]: e for e in container.get("env", [])}
        variable = node_name[2:-1] if node_name.startswith("$(") and node_name.endswith(")") else None
        checks.expect(variable in env and ((env[variable].get("valueFrom") or {}).get("fieldRef") or {})
                      .get("fieldPath") == "metadata.name",
                      f"k8s: --nats-node {node_name!r} is not the pod's name")
    nats_args = [str(a) for c in statefulsets["nats"]["spec"]["template"]["spec"]["containers"]
                 for a in c.get("args", [])] if "nats" in statefulsets else []
    checks.expect("--jetstream" in nats_args, "k8s: nats runs without --jetstream")


def check_daemon_starts(checks, repo, facerelayd):
    """facerelayd on docker/facerelayd.conf, loopback and ephemeral ports, a temporary state
    directory and viewer folder; the health check while it runs and after it stopped."""
    healthcheck = os.path.join(repo, "docker", "healthcheck.sh")
    with tempfile.TemporaryDirectory() as scratch:
        state = os.path.join(scratch, "state")
        viewer = os.path.join(scratch, "viewer")
        os.makedirs(viewer)
        daemon = subprocess.Popen(
            [facerelayd, "--config", os.path.join(repo, "docker", "facerelayd.conf"),
             "--bind-address", "127.0.0.1", "--udp-port", "0", "--tcp-port", "0",
             "--metrics-port", "0", "--state-directory", state, "--viewer-directory", viewer],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = daemon.stdout.readline()
            m = re.search(r"metrics=(\d+)", line)
            if m is None:
                daemon.wait(timeout=30)
                checks.expect(False, f"facerelayd on facerelayd.conf did not start: {line!r} "
                              f"{daemon.stderr.read().strip()}")
                return
            port = m.group(1)
            healthy = subprocess.run(["bash", healthcheck, port], capture_output=True, text=True, timeout=30)
            checks.expect(healthy.returncode == 0,
                          f"docker/healthcheck.sh {port}: unhealthy while facerelayd runs: {healthy.stderr}")
        finally:
            daemon.terminate()
            daemon.wait(timeout=30)
        stopped = subprocess.run(["bash", healthcheck, port], capture_output=True, text=True, timeout=30)
        checks.expect(stopped.returncode != 0, f"docker/healthcheck.sh {port}: healthy with no daemon")


def main():
    if len(sys.argv) < 5:
        print(__doc__, file=sys.stderr)
        return 2
    repo, facerelayd, binaries = sys.argv[1], sys.argv[2], sys.argv[2:]
    tools = {"rig": usage_text(sys.argv[3]), "replay": usage_text(sys.argv[4])}
    checks = Checks()
    known = help_flags(facerelayd)
    checks.expect("--config" in known and "--state-directory" in known,
                  f"facerelayd --help lists no --config/--state-directory: {sorted(known)}")
    conf_text, conf = check_conf(checks, repo, known)
    image = check_dockerfile(checks, repo, conf, binaries)
    check_flags(checks, known, image["entry_args"], "service.Dockerfile ENTRYPOINT")
    check_compose(checks, repo, known, conf, image, tools)
    check_manifests(checks, repo, known, conf, conf_text, image)
    check_daemon_starts(checks, repo, facerelayd)
    for failure in checks.failures:
        print("FAIL:", failure)
    print(f"deploy_files_test: {checks.count} checks, {len(checks.failures)} failed")
    return 1 if checks.failures else 0


if __name__ == "__main__":
    sys.exit(main())
