"""A secured deployment: every process in client mode behind the supervisor's
router, each with its own user and password, and an access-control list.

Who may do what (enforced by the router; a denied put or query is dropped):
- only the controller publishes `command`;
- only the operator (and the controller itself, for `arm`) queries
  `primitive/*`, `estop`, `arm`, `hold`, `cancel` and `sim/*`;
- the controller never queries `sim/*` (the simulator's truth, its resets and
  faults): it sees what a real robot and perception system give it;
- everyone authenticated may subscribe and read `health`/`status`;
- a session without valid credentials cannot connect at all.

`write_secure_deployment(folder)` writes fresh random passwords, the router's
config, one client config per process and a `deploy.json` for
`grasp-hal launch --deploy`. With `tls=True` (needs `openssl`) the router
listens on TLS and every client verifies its certificate.
"""

from __future__ import annotations

import json
import secrets
import shutil
import subprocess
from pathlib import Path
from typing import Any

USERS = ("driver", "controller", "supervisor", "recorder", "operator", "observer")
MOTION_KEYS = ["grasp/*/primitive/**", "grasp/*/estop", "grasp/*/arm", "grasp/*/hold",
               "grasp/*/cancel", "grasp/*/sim/**"]


def acl() -> dict[str, Any]:
    return {
        "enabled": True,
        "default_permission": "allow",
        "rules": [
            {"id": "no_command", "messages": ["put", "delete"], "flows": ["ingress"],
             "permission": "deny", "key_exprs": ["grasp/*/command"]},
            {"id": "no_motion_queries", "messages": ["query"], "flows": ["ingress"],
             "permission": "deny", "key_exprs": MOTION_KEYS},
            # every sim/* key, every way: no asking for the truth or a reset, no hearing
            # one, and no answering one (a queryable of its own would let a controller
            # answer the evaluator's sim/object_pose)
            {"id": "no_truth", "messages": ["put", "delete", "declare_subscriber", "query", "declare_queryable",
                                            "reply"],
             "flows": ["ingress", "egress"], "permission": "deny", "key_exprs": ["grasp/*/sim/**"]},
        ],
        "subjects": [
            {"id": "not_controller", "usernames": [u for u in USERS if u != "controller"]},
            {"id": "not_operator", "usernames": ["driver", "recorder", "observer"]},
            {"id": "the_controller", "usernames": ["controller"]},
        ],
        "policies": [
            {"id": "only_the_controller_commands", "rules": ["no_command"], "subjects": ["not_controller"]},
            {"id": "only_operators_move", "rules": ["no_motion_queries"], "subjects": ["not_operator"]},
            {"id": "the_controller_never_sees_the_truth", "rules": ["no_truth"], "subjects": ["the_controller"]},
        ],
    }


def _certs(folder: Path) -> dict[str, str]:
    if shutil.which("openssl") is None:
        raise RuntimeError("tls: openssl is not installed")
    ca_key, ca, key, csr, cert = (folder / n for n in ("ca.key", "ca.pem", "router.key", "router.csr", "router.pem"))
    run = lambda *a: subprocess.run(a, check=True, capture_output=True)  # noqa: E731
    run("openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "30", "-subj", "/CN=grasp-hal CA",
        "-keyout", str(ca_key), "-out", str(ca))
    run("openssl", "req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=localhost",
        "-keyout", str(key), "-out", str(csr))
    ext = folder / "san.ext"
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    run("openssl", "x509", "-req", "-in", str(csr), "-CA", str(ca), "-CAkey", str(ca_key), "-CAcreateserial",
        "-days", "30", "-extfile", str(ext), "-out", str(cert))
    return {"ca": str(ca), "key": str(key), "cert": str(cert)}


def write_secure_deployment(folder: str | Path, tls: bool = False) -> dict[str, Path]:
    """Write the configs into `folder`; returns the file of each role (and `deploy`)."""
    out = Path(folder).resolve()
    out.mkdir(parents=True, exist_ok=True)
    passwords = {u: secrets.token_urlsafe(16) for u in USERS}
    users = out / "users.txt"
    users.write_text("".join(f"{u}:{p}\n" for u, p in passwords.items()))
    users.chmod(0o600)
    certs = _certs(out) if tls else None
    router: dict[str, Any] = {
        "transport": {"auth": {"usrpwd": {"dictionary_file": str(users)}}},
        "access_control": acl(),
    }
    if certs:
        router["transport"]["link"] = {"tls": {"listen_private_key": certs["key"],
                                               "listen_certificate": certs["cert"]}}
    files: dict[str, Path] = {"router": out / "router.json5"}
    files["router"].write_text(json.dumps(router, indent=1))
    for u in USERS:
        client: dict[str, Any] = {"transport": {"auth": {"usrpwd": {"user": u, "password": passwords[u]}}}}
        if certs:
            client["transport"]["link"] = {"tls": {"root_ca_certificate": certs["ca"]}}
        f = out / f"{u}.json5"
        f.write_text(json.dumps(client, indent=1))
        f.chmod(0o600)
        files[u] = f
    deploy = {"router": "router.json5", "driver": "driver.json5", "controller": "controller.json5",
              "recorder": "recorder.json5", "child_mode": "client"}
    files["deploy"] = out / "deploy.json"
    files["deploy"].write_text(json.dumps(deploy, indent=1))
    return files
