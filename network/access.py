"""Who may talk on a run's keys: Zenoh's own user/password authentication and access
control, with credentials made for each run.

``create(run_dir)`` writes one credential per role and one for tools (the CLI, the
launcher) into ``<run>/credentials/`` (files mode 0600, the directory 0700), and the
router's user/password dictionary. The hub's router admits only those users, and its
access-control list (``acl``) lets each one put and declare only its own keys: the
hub alone grants (its own session is the router, so it needs no rule); a node
answers only on its own ``done`` and ``status`` keys and holds only its own
liveliness token; tools may only ask (status, the input of a node that takes inputs, CAN faults) and
watch liveliness. Everything else is denied. A process without the run's
credentials cannot even connect. A relay (network/relay.py, a router between sites) has
its own user, made only for a run prepared with one; the hub lets it carry what any node or tool behind it may, and the relay
itself holds each of those to its own part with the same list. What a link may carry is
not who wrote it: each node's windows are also sealed with a key of its own
(network/seal.py), so a relay can carry a node's answers but not forge them.
Rules: https://zenoh.io/docs/manual/access-control
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path

from network import fleet, topology
from network.errors import ConfigError, UserError
from network import run_files
from network.seal import Seal

TOOLS = "tools"
RELAY = "relay"
CREDENTIALS_DIR = "credentials"
DICTIONARY_FILE = "router_users.txt"


def run_roles(run_dir: Path) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The participants of the run in ``run_dir`` (a fleet's every robot's nodes), and those
    of them that take outside inputs: from its network description and scenario."""
    try:
        net = topology.read(run_dir)
        scenario = json.loads((Path(run_dir) / run_files.SCENARIO).read_text())
        robots = fleet.robot_count(scenario)
        inputs = net.input_roles(robots)
    except (OSError, ValueError, ConfigError) as err:
        raise UserError(f"{run_dir}: not a prepared run ({err}); runs are made by 'axebot up' or "
                        "'axebot prepare'") from None
    return net.roles(robots), inputs


def create(run_dir: Path, relay: bool = False) -> None:
    """New credentials for a run: one per role and one for tools, never reused; one for a
    relay only where the run has one (``axebot prepare --relay-listen``): a credential
    that exists in no run cannot be stolen from it."""
    folder = private_folder(run_dir / CREDENTIALS_DIR)
    nodes = run_roles(run_dir)[0]
    users = {name: secrets.token_urlsafe(24) for name in (*nodes, TOOLS, *([RELAY] if relay else []))}
    for name, password in users.items():
        # a node's seal key (network/seal.py) is known to the hub and that node alone
        seal = {"seal_key": secrets.token_hex(32)} if name in nodes else {}
        write_private(folder / f"{name}.json", json.dumps({"user": name, "password": password, **seal}) + "\n")
    write_private(folder / DICTIONARY_FILE, "".join(f"{u}:{p}\n" for u, p in users.items()))


def has_relay(run_dir: Path) -> bool:
    """Whether the run was prepared with a relay (its credential exists)."""
    return (Path(run_dir) / CREDENTIALS_DIR / f"{RELAY}.json").exists()


def credential(run_dir: Path, name: str) -> tuple[str, str]:
    path = Path(run_dir) / CREDENTIALS_DIR / f"{name}.json"
    try:
        data = json.loads(path.read_text())
        return data["user"], data["password"]
    except FileNotFoundError:
        raise UserError(f"{path} missing: this run has no credentials for {name!r} "
                        "(runs are made by 'axebot up' or 'axebot prepare')") from None
    except (ValueError, KeyError, TypeError):
        raise UserError(f"{path}: not a credential file") from None


def seal(run_dir: Path, role: str) -> Seal:
    """The seal of ``role``'s windows, from its credential file."""
    path = Path(run_dir) / CREDENTIALS_DIR / f"{role}.json"
    credential(run_dir, role)                 # missing or not a credential: said by that check
    try:
        return Seal(role, bytes.fromhex(json.loads(path.read_text())["seal_key"]))
    except (KeyError, TypeError, ValueError):
        raise UserError(f"{path}: no seal key for {role}'s windows (a credential made before seals; "
                        "prepare the run again)") from None


def dictionary_file(run_dir: Path) -> Path:
    path = Path(run_dir) / CREDENTIALS_DIR / DICTIONARY_FILE
    if not path.exists():
        raise UserError(f"{path} missing: the hub admits only the run's own users "
                        "(runs are made by 'axebot up' or 'axebot prepare')")
    return path


def _rule(rule_id: str, flow: str, messages: list[str], key_exprs: list[str]) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": [flow], "messages": messages, "key_exprs": key_exprs}


def acl(prefix: str, nodes: tuple[str, ...], input_roles: tuple[str, ...] = (), relay: bool = False) -> dict:
    """The router's access-control list for the run under ``prefix`` with these participants,
    outside inputs going to ``input_roles``, and a relay's link if the run has a relay."""
    rules, policies = [], []
    for role in nodes:
        mine = [
            _rule(f"{role}-answers", "ingress", ["put"], [f"{prefix}/{role}/done"]),
            _rule(f"{role}-declares", "ingress", ["declare_subscriber"], [f"{prefix}/{role}/grant"]),
            _rule(f"{role}-serves", "ingress", ["declare_queryable", "reply"], [f"{prefix}/{role}/status"]),
            _rule(f"{role}-alive", "ingress", ["liveliness_token"], [f"{prefix}/alive/{role}/*"]),
            _rule(f"{role}-watches-hub", "ingress", ["declare_liveliness_subscriber"], [f"{prefix}/alive/hub/*"]),
            _rule(f"{role}-granted", "egress", ["put"], [f"{prefix}/{role}/grant"]),
            # a declared publisher sends only while it knows of a subscriber (write-side filtering)
            _rule(f"{role}-heard", "egress", ["declare_subscriber"], [f"{prefix}/*/done"]),
            # `axebot status` asks every role at once (`*/status`): the query reaches each node
            _rule(f"{role}-asked", "egress", ["query"], [f"{prefix}/*/status"]),
            _rule(f"{role}-sees-hub", "egress", ["liveliness_token"], [f"{prefix}/alive/hub/*"]),
        ]
        rules += mine
        policies.append({"id": f"{role}-policy", "rules": [r["id"] for r in mine], "subjects": [role]})
    inputs = [f"{prefix}/{role}/input" for role in input_roles]
    asks = [f"{prefix}/*/status", *inputs, f"{prefix}/hub/can/fault", f"{prefix}/hub/hold"]
    tools = [
        _rule("tools-ask", "ingress", ["query"], asks),
        _rule("tools-hear", "egress", ["reply", "declare_queryable"], asks),
        _rule("tools-watch", "ingress", ["declare_liveliness_subscriber", "liveliness_query"], [f"{prefix}/alive/*/*"]),
        _rule("tools-see", "egress", ["liveliness_token"], [f"{prefix}/alive/*/*"]),
    ]
    rules += tools
    policies.append({"id": "tools-policy", "rules": [r["id"] for r in tools], "subjects": [TOOLS]})
    # a relay's link carries every node and tool behind it; the relay's own copy of this
    # list holds each of those to its part
    if relay:
        policies.append({"id": "relay-policy", "rules": [r["id"] for r in rules], "subjects": [RELAY]})
    subjects = [{"id": name, "usernames": [name]} for name in (*nodes, TOOLS, *([RELAY] if relay else []))]
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def relay_acl(prefix: str, hub_common_name: str, nodes: tuple[str, ...], input_roles: tuple[str, ...] = ()) -> dict:
    """A relay's list: the run's own for the nodes and tools behind it, and the run's keys
    both ways on its link to the hub. That link is known by the hub's TLS certificate
    (its common name, checked against the run's authority): Zenoh's user/password
    authenticates only the side that connects, here the relay itself."""
    rules = acl(prefix, nodes, input_roles, relay=True)
    hub = {"id": "hub-link", "permission": "allow", "flows": ["ingress", "egress"], "messages": ALL_MESSAGES,
           "key_exprs": [f"{prefix}/**"]}
    rules["rules"] = [*rules["rules"], hub]
    rules["subjects"] = [*rules["subjects"], {"id": "hub", "cert_common_names": [hub_common_name]}]
    rules["policies"] = [*rules["policies"], {"id": "hub-policy", "rules": ["hub-link"], "subjects": ["hub"]}]
    return rules


def private_folder(folder: Path) -> Path:
    """A run's folder of secrets: mode 0700, whatever the umask."""
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    os.chmod(folder, 0o700)
    return folder


def write_private(path: Path, data: str | bytes) -> None:
    """Created with mode 0600, so the secret is never readable by others, not even briefly."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb" if isinstance(data, bytes) else "w") as f:
        f.write(data)
    os.chmod(path, 0o600)
