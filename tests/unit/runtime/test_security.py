"""The secure stack's pure parts: the access-control list generated from the services' key
declarations, the listen check, path confinement, and `elle secure init`'s files (openssl).

The rules are checked here with a model of Zenoh's decision (a deny rule whose key expression
includes the message's wins, then an allow rule that includes it, else the default deny:
zenoh/src/net/routing/interceptor/authorization.rs, policy_decision_point); the loopback and
multi-host integration tests check the same rules on a real router.
"""

from __future__ import annotations

import os
import stat
import subprocess

import pytest

from services.common.io import service_io
from services.common.security import (
    Credentials, SecurityError, access_control, check_listen, confine, extra_operators, init_credentials,
    revoke_identity, revoked_identities,
)

NS = "elle"
SERVICES = ("sim", "interface", "perception", "navigation", "manipulation", "executive")


def includes(rule_ke: str, ke: str) -> bool:
    """Whether key expression ``rule_ke`` includes ``ke`` (``*`` one chunk, ``**`` any number;
    a wildcard chunk of ``ke`` is included only by a wildcard at least as wide)."""
    r, k = rule_ke.split("/"), ke.split("/")

    def go(i: int, j: int) -> bool:
        if i == len(r):
            return j == len(k)
        if r[i] == "**":
            return any(go(i + 1, jj) for jj in range(j, len(k) + 1))
        if j == len(k) or k[j] == "**":
            return False
        return (r[i] == "*" or r[i] == k[j]) and go(i + 1, j + 1)

    return go(0, 0)


def decide(acl: dict, identity: str, flow: str, message: str, key: str) -> bool:
    subjects = {s["id"] for s in acl["subjects"] if identity in s.get("cert_common_names", [])}
    rules = {r["id"]: r for r in acl["rules"]}
    mine = [rules[rid] for p in acl["policies"] if subjects & set(p["subjects"]) for rid in p["rules"]]
    hits = [r for r in mine if flow in r["flows"] and message in r["messages"] and any(includes(ke, key) for ke in r["key_exprs"])]
    if any(r["permission"] == "deny" for r in hits):
        return False
    return any(r["permission"] == "allow" for r in hits)


@pytest.fixture(scope="module")
def acl() -> dict:
    return access_control(NS, {n: service_io(n) for n in SERVICES})


def can_put(acl, who, key):
    return decide(acl, who, "ingress", "put", f"{NS}/{key}")


def test_each_hardware_command_has_its_owner_only(acl):
    assert can_put(acl, "navigation", "hw/base/cmd_vel")
    for who in ("perception", "interface", "sim", "operator", "eval", "stranger"):
        assert not can_put(acl, who, "hw/base/cmd_vel"), who
    assert can_put(acl, "interface", "hw/pantilt/cmd") and not can_put(acl, "perception", "hw/pantilt/cmd")
    for key in ("hw/arm/cmd", "hw/gripper/cmd", "hw/zenither/cmd", "hw/tilt/cmd", "hw/pantilt/cmd"):
        writers = [w for w in SERVICES + ("operator", "eval") if can_put(acl, w, key)]
        declared = [n for n in SERVICES if service_io(n) and service_io(n).allows("out", key)]
        assert writers == declared, (key, writers)


def test_only_the_sim_keeps_time_and_publishes_sensors(acl):
    for key in ("sim/clock", "hw/base/odom", "hw/laser/scan", "hw/cam/omni/image", "hw/estop/state", "sim/truth/state"):
        assert [w for w in SERVICES + ("operator", "eval") if can_put(acl, w, key)] == ["sim"], key


def test_wildcard_puts_and_queries_do_not_slip_past(acl):
    for key in ("hw/base/*", "hw/**", "**", "hw/*/cmd_vel"):
        assert not can_put(acl, "perception", key), key
    for key in ("**", "sim/*", "supervisor/*", "sim/**"):
        assert not decide(acl, "perception", "ingress", "query", f"{NS}/{key}"), key
        assert not decide(acl, "operator", "ingress", "query", f"{NS}/{key}") or key == "supervisor/*", key
    # the sim receives queries only on what it serves: a wildcard query is not forwarded to it
    assert not decide(acl, "sim", "egress", "query", f"{NS}/**")
    assert decide(acl, "sim", "egress", "query", f"{NS}/sim/reset")


def test_heartbeats_and_liveliness_tokens_belong_to_their_service(acl):
    for svc in SERVICES:
        assert can_put(acl, svc, f"{svc}/heartbeat")
        assert decide(acl, svc, "ingress", "liveliness_token", f"{NS}/live/{svc}")
        for other in SERVICES + ("operator",):
            if other != svc:
                assert not can_put(acl, other, f"{svc}/heartbeat"), (other, svc)
                assert not decide(acl, other, "ingress", "liveliness_token", f"{NS}/live/{svc}"), (other, svc)
    assert not decide(acl, "perception", "ingress", "liveliness_token", f"{NS}/live/*")
    assert not decide(acl, "operator", "ingress", "liveliness_token", f"{NS}/live/supervisor")


def test_control_queries_are_the_operators(acl):
    for key in ("supervisor/down", "supervisor/restart", "supervisor/status", "sim/reset", "sim/snapshot"):
        assert decide(acl, "operator", "ingress", "query", f"{NS}/{key}"), key
        assert decide(acl, "eval", "ingress", "query", f"{NS}/{key}"), key
        for who in SERVICES + ("stranger",):
            assert not decide(acl, who, "ingress", "query", f"{NS}/{key}"), (who, key)
    assert can_put(acl, "operator", "sim/laser_pointer") and not can_put(acl, "interface", "sim/laser_pointer")
    # the operator calls what services serve, but not the actuators' leases
    assert decide(acl, "operator", "ingress", "query", f"{NS}/navigation/action/drive_to/goal")
    assert not decide(acl, "operator", "ingress", "query", f"{NS}/hw/lease")
    assert decide(acl, "navigation", "ingress", "query", f"{NS}/hw/lease")


def test_truth_is_the_evals_only(acl):
    truth = f"{NS}/sim/truth/state"
    assert decide(acl, "eval", "ingress", "declare_subscriber", truth)
    assert decide(acl, "eval", "egress", "put", truth)
    assert can_put(acl, "sim", "sim/truth/state")
    for who in ("operator", "perception", "interface", "navigation", "sim", "stranger"):
        assert not decide(acl, who, "ingress", "declare_subscriber", truth), who
        assert not decide(acl, who, "egress", "put", truth), who  # not even through a `**` subscription
        assert not decide(acl, who, "ingress", "query", truth), who
    assert decide(acl, "operator", "egress", "put", f"{NS}/hw/base/odom")


def test_estop_engage_by_anyone_authenticated_release_by_the_operator(acl):
    for who in SERVICES + ("operator", "eval"):
        assert can_put(acl, who, "hw/estop"), who
    assert not can_put(acl, "stranger", "hw/estop")
    assert can_put(acl, "operator", "hw/estop/release") and can_put(acl, "eval", "hw/estop/release")
    for who in SERVICES:
        assert not can_put(acl, who, "hw/estop/release"), who


def test_an_unknown_identity_gets_nothing(acl):
    for flow, msg, key in [("ingress", "put", "interface/click/in"), ("ingress", "declare_subscriber", "**"),
                           ("egress", "put", "hw/base/odom"), ("ingress", "query", "supervisor/status"),
                           ("ingress", "liveliness_token", "live/sim"), ("ingress", "declare_queryable", "sim/reset")]:
        assert not decide(acl, "stranger", flow, msg, f"{NS}/{key}"), (flow, msg, key)


def test_listen_beyond_loopback_needs_the_secure_stack():
    assert check_listen(["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tcp/localhost:7447"], secure=False) == []
    for ep in ("tcp/0.0.0.0:7447", "tcp/10.0.0.2:7447", "tcp/[::]:7447", "tls/0.0.0.0:7447"):
        with pytest.raises(SecurityError, match="beyond loopback"):
            check_listen([ep], secure=False)
        assert "INSECURE" in check_listen([ep], secure=False, allow_insecure=True)[0]
    assert check_listen(["tls/0.0.0.0:7447"], secure=True) == []
    with pytest.raises(SecurityError, match="tls/ endpoints only"):
        check_listen(["tls/0.0.0.0:7447", "tcp/127.0.0.1:7447"], secure=True)


def test_confine(tmp_path):
    root = tmp_path / "runs"
    (root / "a").mkdir(parents=True)
    assert confine("a/b", [root]) == (root / "a" / "b").resolve()
    assert confine(str(root / "x"), [root]) == (root / "x").resolve()
    for bad in ("/etc", "../x", str(root) + "/../../etc", str(tmp_path / "runs2")):
        with pytest.raises(ValueError, match="outside the allowed folders"):
            confine(bad, [root], what="snapshot folder")
    os.symlink("/etc", root / "link")
    with pytest.raises(ValueError, match="outside"):
        confine("link/x", [root])


def test_secure_init_writes_a_ca_and_private_certificates(tmp_path):
    d = tmp_path / "secure"
    files = init_credentials(d, ["extra"], ["10.9.8.7", "robot.local"], days=2)
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    for p in d.iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o600, p
    names = {p.stem for p in files if p.suffix == ".pem"}
    assert {"ca", "router", "operator", "eval", "extra", *SERVICES} <= names

    def text(name: str) -> str:
        return subprocess.run(["openssl", "x509", "-in", str(d / f"{name}.pem"), "-noout", "-text"],
                              capture_output=True, text=True, check=True).stdout

    router = text("router")
    assert "TLS Web Server Authentication" in router and "10.9.8.7" in router and "robot.local" in router
    nav = text("navigation")
    assert "Subject: CN = navigation" in nav and "TLS Web Client Authentication" in nav and "Server" not in nav
    ok = subprocess.run(["openssl", "verify", "-CAfile", str(d / "ca.pem"), str(d / "perception.pem")], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    # a second run keeps the CA (identities join the same stack); certificates are remade
    ca = (d / "ca.pem").read_bytes()
    init_credentials(d, [], [])
    assert (d / "ca.pem").read_bytes() == ca
    Credentials(dir=str(d), identity="sim").check()
    os.chmod(d / "sim.key", 0o644)
    with pytest.raises(SecurityError, match="readable by others"):
        Credentials(dir=str(d), identity="sim").check()
    with pytest.raises(SecurityError, match="missing"):
        Credentials(dir=str(d), identity="nobody").check()


def test_another_operator_console_and_revocation():
    """`operator-<device>` has the operator's rights; a revoked identity has no subject, so a
    session with (a copy of) its certificate gets nothing, the other operators keep theirs."""
    ios = {n: service_io(n) for n in SERVICES}
    acl = access_control(NS, ios, operators=["operator-tablet", "operator-lost", "opera"])
    for who in ("operator", "operator-tablet", "operator-lost"):
        assert can_put(acl, who, "hw/estop/release") and decide(acl, who, "ingress", "query", f"{NS}/supervisor/restart"), who
    assert not can_put(acl, "opera", "hw/estop/release"), "only operator-<device> names are operators"
    acl = access_control(NS, ios, operators=["operator-tablet", "operator-lost"], revoked=["operator-lost", "navigation"])
    assert can_put(acl, "operator-tablet", "hw/estop/release") and can_put(acl, "operator", "hw/estop/release")
    for who in ("operator-lost", "navigation"):
        for flow, msg, key in [("ingress", "put", "hw/estop"), ("ingress", "put", "hw/base/cmd_vel"),
                               ("ingress", "declare_subscriber", f"**"), ("ingress", "query", "supervisor/status"),
                               ("ingress", "liveliness_token", "live/navigation"), ("egress", "put", "hw/base/odom")]:
            assert not decide(acl, who, flow, msg, f"{NS}/{key}"), (who, flow, msg, key)
    ids = {s["id"] for s in acl["subjects"]}
    assert "operator-lost" not in ids and "navigation" not in ids
    assert all(set(p["subjects"]) <= ids for p in acl["policies"]), "a policy names a subject that is not there"
    acl = access_control(NS, ios, revoked=["eval"])
    assert not decide(acl, "eval", "ingress", "declare_subscriber", f"{NS}/sim/truth/state")
    assert all(set(p["subjects"]) <= {s["id"] for s in acl["subjects"]} for p in acl["policies"])


def test_revoke_lists_the_name_deletes_its_files_and_is_not_reissued(tmp_path):
    d = tmp_path / "secure"
    init_credentials(d, ["operator-tablet", "operator-lost"], [], days=2)
    assert extra_operators(d) == ["operator-lost", "operator-tablet"]
    gone = revoke_identity(d, "operator-lost")
    assert {p.name for p in gone} == {"operator-lost.pem", "operator-lost.key"}
    assert revoked_identities(d) == {"operator-lost"} and extra_operators(d) == ["operator-tablet"]
    assert stat.S_IMODE((d / "revoked.txt").stat().st_mode) == 0o600
    revoke_identity(d, "operator-lost")  # twice: listed once
    assert (d / "revoked.txt").read_text().split() == ["operator-lost"]
    with pytest.raises(SecurityError, match="revoked under this CA"):
        init_credentials(d, ["operator-lost"], [])
    init_credentials(d, [], [])  # the others are remade; the revoked one stays out
    assert not (d / "operator-lost.pem").exists()
    with pytest.raises(SecurityError, match="router"):
        revoke_identity(d, "router")
    init_credentials(d, ["operator-lost"], [], force=True)  # a new CA: the list is cleared
    assert revoked_identities(d) == set() and (d / "operator-lost.pem").exists()


def test_compose_secure_is_the_sim_stack_secured():
    from services.supervisor.stack import load_stack

    plain, secure = load_stack("compose/sim.toml"), load_stack("compose/secure.toml")
    assert secure.security.enabled and secure.zenoh.listen == ["tls/127.0.0.1:7447"]
    assert secure.services == plain.services and secure.namespace == plain.namespace
    assert secure.check_listen() == [] and plain.check_listen() == []
    assert not plain.security.enabled
