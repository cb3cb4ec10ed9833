"""Endpoints, certificates and options for nodes on other hosts, without a network."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from axebot.networks import resolve
from network import access, tls, zenoh_config
from network.errors import UserError
from network.process import base_arguments, resolve_endpoints

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("endpoint", ["tcp/127.0.0.1:7447", "tls/10.213.0.1:7447", "tls/hub:7447",
                                      "tls/robot.example.org:7447", "tls/[fd00::1]:7447", "tls/127.0.0.1:1"])
def test_loopback_tcp_and_named_tls_endpoints_are_allowed(endpoint):
    assert zenoh_config.check_endpoint(endpoint) == endpoint


@pytest.mark.parametrize("endpoint, said", [
    ("tcp/10.213.0.1:7447", "a link that leaves this host uses TLS"),
    ("tcp/hub:7447", "a link that leaves this host uses TLS"),
    ("tls/0.0.0.0:7447", "not a wildcard"),
    ("tls/[::]:7447", "not a wildcard"),
    ("tls/224.0.0.224:7447", "not a wildcard or multicast"),
    ("tls/10.0.0.300:7447", "is not an IP address"),
    ("tls/10.213.0.1:0", "port must be 1-65535"),
    ("udp/127.0.0.1:7447", "use tcp/127.0.0.1:<port>"),
    ("quic/10.0.0.1:7447", "use tcp/127.0.0.1:<port>"),
])
def test_anything_else_is_refused_in_one_line_saying_why(endpoint, said):
    with pytest.raises(UserError, match=said.replace("(", r"\(").replace(")", r"\)")):
        zenoh_config.check_endpoint(endpoint)


def test_a_tls_client_needs_the_runs_authority_and_listens_nowhere(tmp_path):
    with pytest.raises(UserError, match="certificate authority"):
        zenoh_config.client_config("tls/10.213.0.1:7447")
    conf = zenoh_config.client_config("tls/10.213.0.1:7447", ("psoc", "pw"), tmp_path / "ca.pem")
    eff = zenoh_config.effective(conf)
    assert eff["listen/endpoints"] == [] and eff["connect/endpoints"] == ["tls/10.213.0.1:7447"]
    assert eff["scouting/multicast/enabled"] is False and eff["scouting/gossip/enabled"] is False
    assert eff["transport/link/tls/root_ca_certificate"] == str(tmp_path / "ca.pem")
    with pytest.raises(UserError, match="certificate and key"):
        zenoh_config.router_config("tcp/127.0.0.1:7447", listen=["tls/10.213.0.1:7447"])
    router = zenoh_config.router_config("tcp/127.0.0.1:7447", listen=["tls/10.213.0.1:7447"],
                                        server_tls=(tmp_path / "c.pem", tmp_path / "k.pem"))
    assert zenoh_config.effective(router)["listen/endpoints"] == ["tcp/127.0.0.1:7447", "tls/10.213.0.1:7447"]


def test_a_runs_certificates_name_exactly_its_routers_addresses_and_are_private(tmp_path):
    from cryptography import x509
    tls.create(tmp_path, {"hub": ["10.213.0.1", "hub"], "relay": []})
    files = {p.name: p for p in (tmp_path / "tls").iterdir()}
    assert sorted(files) == ["ca.pem", "hub-key.pem", "hub.pem"]          # no relay asked, no relay made
    assert (tmp_path / "tls").stat().st_mode & 0o777 == 0o700
    assert all(p.stat().st_mode & 0o777 == 0o600 for p in files.values())
    assert not [n for n in files if "ca" in n and "key" in n]           # the authority's key is never kept
    cert = x509.load_pem_x509_certificate(files["hub.pem"].read_bytes())
    ca = x509.load_pem_x509_certificate(files["ca.pem"].read_bytes())
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert [str(ip) for ip in san.get_values_for_type(x509.IPAddress)] == ["10.213.0.1"]
    assert san.get_values_for_type(x509.DNSName) == ["hub"]
    assert cert.issuer == ca.subject
    cert.verify_directly_issued_by(ca)
    assert cert.subject.rfc4514_string() == f"CN={tls.common_name('hub')}"
    tls.create(tmp_path / "other", {"hub": ["10.213.0.1"]})
    assert (tmp_path / "other" / "tls" / "ca.pem").read_bytes() != files["ca.pem"].read_bytes()   # per run


def test_a_node_takes_its_router_from_the_option_else_the_environment_else_run_json(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps({"run_id": "r", "router": "tcp/127.0.0.1:7447",
                                                   "key_prefix": "axebot/r"}))
    parser = base_arguments("psoc", "test")
    args = resolve_endpoints(parser.parse_args(["--run-dir", str(tmp_path)]), env={})
    assert (args.router, args.key_prefix) == ("tcp/127.0.0.1:7447", "axebot/r")
    env = {"AXEBOT_ROUTER": "tls/10.213.0.1:7447"}
    assert resolve_endpoints(parser.parse_args(["--run-dir", str(tmp_path)]), env=env).router == env["AXEBOT_ROUTER"]
    given = parser.parse_args(["--run-dir", str(tmp_path), "--router", "tls/hub:7447"])
    assert resolve_endpoints(given, env=env).router == "tls/hub:7447"
    with pytest.raises(UserError, match="leaves this host uses TLS"):
        resolve_endpoints(parser.parse_args(["--run-dir", str(tmp_path), "--router", "tcp/10.0.0.1:7447"]), env={})


def test_a_relay_may_carry_what_its_nodes_may_and_knows_the_hub_by_its_certificate():
    nodes = resolve("axebot").roles()
    assert all(p["subjects"] != [access.RELAY] for p in access.acl("axebot/r", nodes, ("netpc",))["policies"])
    hub_acl = access.acl("axebot/r", nodes, ("netpc",), relay=True)
    relay = next(p for p in hub_acl["policies"] if p["subjects"] == [access.RELAY])
    assert set(relay["rules"]) == {r["id"] for r in hub_acl["rules"]}
    at_relay = access.relay_acl("axebot/r", tls.common_name("hub"), nodes, ("netpc",))
    assert at_relay["default_permission"] == "deny"
    assert {"id": "hub", "cert_common_names": ["axebot hub"]} in at_relay["subjects"]
    link = next(r for r in at_relay["rules"] if r["id"] == "hub-link")
    assert link["key_exprs"] == ["axebot/r/**"]


def _axebot(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "axebot.cli", *args], capture_output=True, text=True,
                          timeout=60, cwd=cwd, env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})


def test_prepare_with_listen_writes_the_endpoints_and_certificates_into_the_run(tmp_path):
    out = _axebot("prepare", "--scenario", "idle", "--run-dir", "r", "--run-id", "r",
                  "--router", "tcp/127.0.0.1:7447", "--socketcand-port", "29536",
                  "--listen", "tls/10.213.0.1:7447", "--relay-listen", "tls/10.213.0.6:7447", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    info = json.loads((tmp_path / "r" / "run.json").read_text())
    assert info["router"] == "tcp/127.0.0.1:7447" and info["listen"] == ["tls/10.213.0.1:7447"]
    assert sorted(p.name for p in (tmp_path / "r" / "tls").iterdir()) == [
        "ca.pem", "hub-key.pem", "hub.pem", "relay-key.pem", "relay.pem"]
    # without --listen nothing is made: loopback needs no certificate
    out = _axebot("prepare", "--scenario", "idle", "--run-dir", "l", "--run-id", "l",
                  "--router", "tcp/127.0.0.1:7447", "--socketcand-port", "29536", cwd=tmp_path)
    assert out.returncode == 0 and not (tmp_path / "l" / "tls").exists()


@pytest.mark.parametrize("args, said", [
    (("prepare", "--run-dir", "x", "--run-id", "x", "--router", "tls/10.0.0.1:7447", "--socketcand-port", "1"),
     "the hub's own endpoint is tcp/127.0.0.1:<port>"),
    (("prepare", "--run-dir", "x", "--run-id", "x", "--router", "tcp/127.0.0.1:7447", "--socketcand-port", "1",
      "--listen", "tcp/0.0.0.0:7447"), "plain TCP is only for tcp/127.0.0.1"),
    (("prepare", "--run-dir", "x", "--run-id", "x", "--router", "tcp/127.0.0.1:7447", "--socketcand-port", "1",
      "--listen", "tls/10.0.0.1:7447", "--tls-ca", "ca.pem"), "go together"),
    (("up", "--inline", "--duration", "1", "--listen", "tls/10.0.0.1:7447"), "an --inline run has no router"),
])
def test_bad_host_options_get_one_line_and_write_nothing(tmp_path, args, said):
    out = _axebot(*args, cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    assert said in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert not (tmp_path / "x").exists() and not (tmp_path / "runs").exists()


def test_the_users_own_certificates_are_copied_in_private(tmp_path):
    tls.create(tmp_path / "mine", {"hub": ["10.213.0.1"]})
    mine = tmp_path / "mine" / "tls"
    out = _axebot("prepare", "--scenario", "idle", "--run-dir", "r", "--run-id", "r",
                  "--router", "tcp/127.0.0.1:7447", "--socketcand-port", "29536", "--listen", "tls/10.213.0.1:7447",
                  "--tls-ca", str(mine / "ca.pem"), "--tls-cert", str(mine / "hub.pem"),
                  "--tls-key", str(mine / "hub-key.pem"), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    for name in ("ca.pem", "hub.pem", "hub-key.pem"):
        copied = tmp_path / "r" / "tls" / name
        assert copied.read_bytes() == (mine / name).read_bytes() and copied.stat().st_mode & 0o777 == 0o600


def test_socketcand_leaves_loopback_only_for_an_address_the_user_named_never_a_wildcard():
    from network.can.socketcand import SocketcandServer
    with pytest.raises(ValueError, match="only a loopback address"):
        SocketcandServer(host="10.213.0.1")
    for wildcard in ("0.0.0.0", "::", ""):
        with pytest.raises(ValueError, match="not a wildcard"):
            SocketcandServer(host=wildcard, named_by_user=True)


def test_a_relay_joins_the_hub_only_over_tls(tmp_path):
    from network.relay import relay_config
    with pytest.raises(UserError, match="a relay joins the hub over tls"):
        relay_config(tmp_path, "axebot/r", ["tls/10.213.0.6:7447"], "tcp/127.0.0.1:7447", tls.common_name("hub"))


def test_a_relay_credential_exists_only_in_a_run_prepared_with_a_relay(tmp_path):
    from harness.live_run import axebot
    common = ["--router", "tcp/127.0.0.1:7447", "--socketcand-port", "29536", "--run-id", "r"]
    assert axebot("prepare", "--run-dir", str(tmp_path / "plain"), *common).returncode == 0
    assert not (tmp_path / "plain" / "credentials" / "relay.json").exists()
    assert "relay:" not in (tmp_path / "plain" / "credentials" / "router_users.txt").read_text()
    out = axebot("prepare", "--run-dir", str(tmp_path / "relayed"), *common, "--listen", "tls/10.213.0.1:7448",
                 "--relay-listen", "tls/10.213.0.9:7448")
    assert out.returncode == 0, out.stderr
    assert access.credential(tmp_path / "relayed", access.RELAY)[0] == "relay"


def test_each_nodes_seal_key_is_in_its_own_credential_alone(tmp_path):
    """A node's windows are sealed with a key only the hub and that node hold: not in the
    router's user list a relay's site gets, not in the relay's or the tools' credential, and
    different for every node; what one node's key seals, no other key opens."""
    from harness.live_run import axebot
    from network.seal import DONE, Seal
    from network.window import ProtocolError
    out = axebot("prepare", "--run-dir", str(tmp_path / "r"), "--router", "tcp/127.0.0.1:7447",
                 "--socketcand-port", "29536", "--run-id", "r", "--listen", "tls/10.213.0.1:7448",
                 "--relay-listen", "tls/10.213.0.9:7448")
    assert out.returncode == 0, out.stderr
    run = tmp_path / "r"
    roles = access.run_roles(run)[0]
    keys = {role: json.loads((run / "credentials" / f"{role}.json").read_text())["seal_key"] for role in roles}
    assert len(set(keys.values())) == len(roles) and all(len(k) == 64 for k in keys.values())
    others = [(run / "credentials" / name).read_text() for name in ("router_users.txt", "relay.json", "tools.json")]
    assert not any(key in text for key in keys.values() for text in others)
    for who in (access.RELAY, access.TOOLS):
        with pytest.raises(UserError, match="no seal key"):
            access.seal(run, who)
    sealed = access.seal(run, "psoc").close(DONE, b"an answer")
    assert access.seal(run, "psoc").open(DONE, sealed) == b"an answer"
    for role in set(roles) - {"psoc"}:
        with pytest.raises(ProtocolError, match="not sealed with psoc's key"):
            Seal("psoc", bytes.fromhex(keys[role])).open(DONE, sealed)
    with pytest.raises(ProtocolError):
        access.seal(run, "psoc").open(b"grant", sealed)          # a done is never taken for a grant
