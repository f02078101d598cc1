#!/usr/bin/env python3
"""The compose file, the systemd units and config/services.json say the same.

For every service (camera, referee, clock, web, mechatag):
  - a section in services.json, a unit deploy/systemd/raf-NAME.service and a
    compose service NAME, all running raf-NAME;
  - the same arguments in the unit's ExecStart and the compose command, once
    the configuration folder (--config or RAF_CONFIG_DIR, /etc/raf in both)
    and ${VARIABLES} are resolved: compose defaults against deploy/systemd/raf.env;
  - every option they pass is one the built program accepts (its --help);
  - any endpoint or port they pass, and any port the compose file maps, is
    the one services.json gives (host networking: the config is the truth);
  - the image's RAF_CONFIG_DIR is the folder both use.

usage: check_in_step.py SOURCE_DIR BUILD_DIR        (the shipped files: must pass)
       check_in_step.py --self-test SOURCE_DIR BUILD_DIR   (mutated copies: each must fail)
"""
import json
import pathlib
import re
import shlex
import shutil
import subprocess
import sys
import tempfile

import yaml

SERVICES = ["camera", "referee", "clock", "web", "mechatag"]
CONFIG_DIR = "/etc/raf"
# Options whose value is an endpoint or port in services.json.
ENDPOINT_OPTIONS = {
    "camera": {"--pub": ("camera", "pub_bind")},
    "mechatag": {"--bind": ("mechatag", "router_bind")},
    "web": {"--port": ("web", "http_port"), "--bind": ("web", "http_bind")},
}


def unit_file(path):
    """Key=value lines of a unit (a key may repeat: Environment)."""
    entries = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith(("#", ";", "[")) and "=" in line:
            key, value = line.split("=", 1)
            entries.append((key.strip(), value.strip()))
    return entries


def env_file(path):
    values = {}
    for line in path.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#") and "=" in line:
            key, value = line.split("=", 1)
            values[key.strip()] = value.strip().strip('"')
    return values


def resolve(arg, defaults, where, problems):
    """${VAR} and ${VAR:-default}: the default given, else the env file's value."""
    def sub(m):
        name, default = m.group(1), m.group(3)
        if default is not None:
            if name in defaults and defaults[name] != default:
                problems.append(f"{where}: ${{{name}}} defaults to '{default}', raf.env says '{defaults[name]}'")
            return default
        if name not in defaults:
            problems.append(f"{where}: ${{{name}}} has no value in deploy/systemd/raf.env")
            return ""
        return defaults[name]
    return re.sub(r"\$\{(\w+)(:-([^}]*))?\}", sub, arg)


def split_config(argv, env, where, problems):
    """The arguments without --config DIR; the folder from --config or RAF_CONFIG_DIR."""
    rest, config = [], env.get("RAF_CONFIG_DIR")
    i = 0
    while i < len(argv):
        if argv[i] == "--config" and i + 1 < len(argv):
            config = argv[i + 1]
            i += 2
            continue
        rest.append(argv[i])
        i += 1
    if config != CONFIG_DIR:
        problems.append(f"{where}: configuration folder '{config}', expected {CONFIG_DIR}")
    return rest


def options_of(argv):
    return {a.split("=", 1)[0]: (a.split("=", 1)[1] if "=" in a else None) for a in argv if a.startswith("--")}


def option_values(argv):
    values = {}
    for i, a in enumerate(argv):
        if a.startswith("--"):
            values[a] = argv[i + 1] if i + 1 < len(argv) and not argv[i + 1].startswith("--") else None
    return values


def endpoint_port(value):
    m = re.search(r":(\d+)$", str(value))
    return int(m.group(1)) if m else None


def help_text(build, program, cache={}):
    if program not in cache:
        found = list((build / "services").glob(f"*/{program}"))
        if not found:
            cache[program] = None
        else:
            r = subprocess.run([str(found[0]), "--help"], capture_output=True, text=True, timeout=10)
            cache[program] = r.stdout + r.stderr
    return cache[program]


def check(src, build):
    problems = []
    services = json.loads((src / "config" / "services.json").read_text())
    compose = yaml.safe_load((src / "docker-compose.yml").read_text())["services"]
    defaults = env_file(src / "deploy" / "systemd" / "raf.env")
    dockerfile = (src / "deploy" / "docker" / "Dockerfile").read_text()
    if f"RAF_CONFIG_DIR={CONFIG_DIR}" not in dockerfile:
        problems.append(f"Dockerfile: the image's RAF_CONFIG_DIR is not {CONFIG_DIR}")
    units = {p.stem: p for p in (src / "deploy" / "systemd").glob("raf-*.service")}
    expected = {f"raf-{n}" for n in SERVICES}
    for extra in sorted(set(units) - expected):
        problems.append(f"{extra}.service: no such service in services.json")
    for extra in sorted(set(compose) - set(SERVICES)):
        problems.append(f"docker-compose.yml: service '{extra}' is not in services.json")
    for name in SERVICES:
        if name not in services:
            problems.append(f"services.json: no '{name}' section")
        if f"raf-{name}" not in units or name not in compose:
            problems.append(f"{name}: missing its " + ("unit" if f"raf-{name}" not in units else "compose service"))
            continue
        # The unit.
        entries = unit_file(units[f"raf-{name}"])
        uenv = {}
        for key, value in entries:
            if key == "Environment":
                for item in shlex.split(value):
                    k, _, v = item.partition("=")
                    uenv[k] = v
        exec_start = next((v for k, v in entries if k == "ExecStart"), "")
        uwhere = f"raf-{name}.service"
        uargv = [resolve(a, defaults, uwhere, problems) for a in shlex.split(exec_start)]
        if not uargv:
            problems.append(f"{uwhere}: no ExecStart")
            continue
        uprog = pathlib.PurePath(uargv[0]).name
        uargs = split_config(uargv[1:], uenv, uwhere, problems)
        # The compose service.
        svc = compose[name]
        cwhere = f"docker-compose.yml {name}"
        cenv = svc.get("environment") or {}
        if isinstance(cenv, list):
            cenv = dict(item.split("=", 1) for item in cenv)
        cargv = [resolve(str(a), defaults, cwhere, problems) for a in (svc.get("command") or [])]
        if not cargv:
            problems.append(f"{cwhere}: no command")
            continue
        cprog = cargv[0]
        cargs = split_config(cargv[1:], cenv, cwhere, problems)
        if svc.get("network_mode") != "host":
            problems.append(f"{cwhere}: network_mode is not host (the ports in services.json are the host's)")
        # Same program, same arguments.
        if uprog != f"raf-{name}" or cprog != f"raf-{name}":
            problems.append(f"{name}: the unit runs {uprog}, compose runs {cprog}, expected raf-{name}")
        if uargs != cargs:
            problems.append(f"{name}: arguments differ: unit {uargs}, compose {cargs}")
        # Options the program accepts.
        text = help_text(build, f"raf-{name}")
        if text is None:
            problems.append(f"{name}: raf-{name} is not built in {build}")
        else:
            for opt in sorted(set(options_of(uargs)) | set(options_of(cargs))):
                if not re.search(rf"(^|[\s,]){re.escape(opt)}\b", text):
                    problems.append(f"{name}: raf-{name} has no option {opt} (see its --help)")
        # Endpoints and ports against services.json.
        for argv, where in ((uargs, uwhere), (cargs, cwhere)):
            for opt, value in option_values(argv).items():
                if opt in ENDPOINT_OPTIONS.get(name, {}):
                    section, key = ENDPOINT_OPTIONS[name][opt]
                    want = services.get(section, {}).get(key)
                    if str(value) != str(want) and endpoint_port(value) != endpoint_port(want):
                        problems.append(f"{where}: {opt} {value}, services.json {section}.{key} is {want}")
        own_ports = {endpoint_port(v) for k, v in services.get(name, {}).items()
                     if isinstance(v, (str, int)) and (k.endswith("_bind") or k.endswith("_port"))}
        own_ports.discard(None)
        if name == "web":
            own_ports.add(services["web"].get("http_port"))
        for mapping in svc.get("ports") or []:
            port = int(str(mapping).split(":")[-1].split("/")[0])
            if port not in own_ports:
                problems.append(f"{cwhere}: maps port {port}, services.json gives {name} {sorted(own_ports)}")
    return problems


def mutate(src, tmp, what):
    """A copy of the deployment files with one mistake."""
    dst = tmp / what
    for rel in ("config", "deploy"):
        shutil.copytree(src / rel, dst / rel)
    shutil.copy(src / "docker-compose.yml", dst / "docker-compose.yml")
    compose = (dst / "docker-compose.yml").read_text()
    if what == "compose-argument":
        compose = compose.replace('"--intrinsics", "/etc/raf/intrinsics.yml"', '"--intrinsics", "/etc/raf/k.yml"')
    elif what == "compose-port":
        compose = compose.replace('command: ["raf-mechatag"]', 'command: ["raf-mechatag", "--bind", "tcp://*:5999"]')
    elif what == "unit-config":
        unit = dst / "deploy" / "systemd" / "raf-clock.service"
        unit.write_text(unit.read_text().replace("--config /etc/raf", "--config /etc/raf-old"))
    elif what == "unit-option":
        unit = dst / "deploy" / "systemd" / "raf-referee.service"
        unit.write_text(unit.read_text().replace("--config /etc/raf", "--config /etc/raf --no-such-flag"))
        compose = compose.replace('command: ["raf-referee"]', 'command: ["raf-referee", "--no-such-flag"]')
    elif what == "services-port":
        services = json.loads((dst / "config" / "services.json").read_text())
        services["mechatag"]["router_bind"] = "tcp://*:5999"
        (dst / "config" / "services.json").write_text(json.dumps(services))
        compose = compose.replace('command: ["raf-mechatag"]', 'command: ["raf-mechatag", "--bind", "tcp://*:5571"]')
        unit = dst / "deploy" / "systemd" / "raf-mechatag.service"
        unit.write_text(unit.read_text().replace("--config /etc/raf", "--config /etc/raf --bind tcp://*:5571"))
    elif what == "env-default":
        env = dst / "deploy" / "systemd" / "raf.env"
        env.write_text(re.sub(r"RAF_CAMERA_SOURCE=.*", "RAF_CAMERA_SOURCE=v4l2:/dev/video0", env.read_text()))
    (dst / "docker-compose.yml").write_text(compose)
    if compose == (src / "docker-compose.yml").read_text() and what.startswith("compose"):
        raise SystemExit(f"self-test {what}: the mutation did not apply (the compose file changed?)")
    return dst


def main():
    args = sys.argv[1:]
    self_test = args[:1] == ["--self-test"]
    if self_test:
        args = args[1:]
    if len(args) != 2:
        print(__doc__)
        return 2
    src, build = pathlib.Path(args[0]).resolve(), pathlib.Path(args[1]).resolve()
    if not self_test:
        problems = check(src, build)
        for p in problems:
            print(f"FAIL: {p}")
        print(f"{len(SERVICES)} services: units, compose and services.json "
              + ("in step" if not problems else f"{len(problems)} mismatches"))
        return 1 if problems else 0
    # Each mistake, and words the report of it must contain.
    cases = {"compose-argument": "camera: arguments differ", "compose-port": "--bind tcp://*:5999, services.json",
             "unit-config": "configuration folder '/etc/raf-old'", "unit-option": "has no option --no-such-flag",
             "services-port": "--bind tcp://*:5571, services.json mechatag.router_bind is tcp://*:5999",
             "env-default": "raf.env says 'v4l2:/dev/video0'"}
    baseline = check(src, build)
    if baseline:
        print("the shipped files do not pass, so no mutation can be judged:\n  " + "\n  ".join(baseline))
        return 1
    missed = []
    with tempfile.TemporaryDirectory() as tmp:
        for case, words in cases.items():
            problems = check(mutate(src, pathlib.Path(tmp), case), build)
            hit = next((p for p in problems if words in p), None)
            print(f"{case}: " + (f"caught: {hit}" if hit else f"NOT CAUGHT (wanted '{words}', got {problems})"))
            if not hit:
                missed.append(case)
    print(f"{len(cases) - len(missed)} passed, {len(missed)} failed")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
