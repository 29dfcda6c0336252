"""The secure stack: a dev CA and one certificate per identity, Zenoh mTLS, an access-control
list generated from the services' key declarations, and path confinement (issue 14, items 6-7).

    elle secure init [--dir DIR] [--host 10.0.0.2]     # CA + a cert per identity, 0600 files
    elle up --secure                                   # or: elle up compose/secure.toml
    ELLE_SECURE_DIR=DIR ELLE_IDENTITY=operator ELLE_CONNECT=tls/127.0.0.1:7447 elle status

**Authentication** is mutual TLS: the router (the supervisor) listens on ``tls/`` endpoints only,
with ``enable_mtls``; every session presents a certificate signed by the stack's CA, whose common
name is its identity: a service's name (``sim``, ``navigation``, ...), ``operator`` (the person's
console: ``elle``), ``eval`` (the referee) or ``router``. A client without a certificate of that
CA does not get a session at all.

**Authorisation** is Zenoh's access control on the router, ``default_permission: deny``, one
subject per certificate common name. What a service may *write* (put, declare a queryable, reply,
query, declare a liveliness token) is exactly what its ``services/<name>/io.py`` declares
(`ServiceIO`: outputs, served queries and actions, called queries and actions) plus the runtime's
own keys (its heartbeat and lease-alive beat, its liveliness token), so each hardware command, heartbeat and liveliness
token has one writer: ``hw/base/cmd_vel`` only navigation. Reading (subscribing, receiving
samples, liveliness) is open to every authenticated identity except the outputs a service
declares ``eval_only`` (the sim's ground truth), which only ``eval`` may subscribe to, receive or
query. The operator (and the
eval, which plays the user) may put clicks, click requests, the interface's listen switch, the
laser pointer and the estop release, and call the supervisor's and the sim's control queries and
every query and action a service serves; every identity may *engage* the estop
(``hw/estop``), only operator and eval may *release* it (``hw/estop/release``).

Why an allowlist and not "allow all but the protected keys": Zenoh checks a deny rule only when
its key expression *includes* the message's, so a deny on ``ns/hw/base/cmd_vel`` does not stop a
put or a query on ``ns/hw/**``; allow rules on exact keys (and ``*`` segments) do.

**More operator consoles, and revocation.** An identity named ``operator-<device>`` (``elle secure
init --identity operator-tablet``) has the operator's rights. ``elle secure revoke NAME`` lists
NAME in ``<dir>/revoked.txt`` and deletes its certificate and key there: the generated access
control then has no subject for it, so a session presenting a copy of that certificate (right CA,
valid) gets nothing at all — like any identity the stack does not know — while the other
operators' work. The router applies it at its next start. A revoked name cannot be issued again
under the same CA (its old copies would get back in); ``elle secure init --force`` (a new CA:
every old certificate stops verifying) clears the list. Zenoh's TLS has no revocation list, so
this is the access control's doing, not the handshake's.

**Confinement**: the sim writes snapshots only under its snapshot roots (the run folder, ``runs/``)
and loads scenarios only from ``services/sim/scenarios`` and configured dirs (`confine`).

This module is pure (no zenoh import): it returns config values the bus inserts.
"""

from __future__ import annotations

import ipaddress
import os
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path
from typing import Any, Iterable, Mapping

from pydantic import BaseModel, Field

OPERATOR = "operator"
EVAL = "eval"
ROUTER = "router"
CLIENT_IDENTITIES = (OPERATOR, EVAL)
SERVICE_IDENTITIES = ("sim", "interface", "perception", "navigation", "manipulation", "executive")
CA_NAME = "elle-dev-ca"
REVOKED_FILE = "revoked.txt"
"""In the credentials folder: one revoked identity per line (`revoke_identity`)."""


def is_operator_identity(name: str) -> bool:
    """``operator`` or ``operator-<device>``: an operator console's identity."""
    return name == OPERATOR or name.startswith(OPERATOR + "-")


def revoked_identities(directory: str | Path) -> set[str]:
    """The identities listed in ``<directory>/revoked.txt`` (none if there is no such file)."""
    path = Path(directory).expanduser() / REVOKED_FILE
    if not path.is_file():
        return set()
    return {line.strip() for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")}


def extra_operators(directory: str | Path) -> list[str]:
    """The ``operator-<device>`` identities with a certificate in ``directory``."""
    return sorted(p.stem for p in Path(directory).expanduser().glob(f"{OPERATOR}-*.pem"))


def revoke_identity(directory: str | Path, name: str) -> list[Path]:
    """List ``name`` in ``revoked.txt`` (0600) and delete its certificate and key in
    ``directory``; returns the files deleted. The router's own identity cannot be revoked this
    way (a new CA: ``elle secure init --force``)."""
    d = Path(directory).expanduser()
    Credentials(dir=str(d), identity=name)  # validates the name
    if name == ROUTER:
        raise SecurityError("the router's certificate cannot be revoked by name: make a new CA (`elle secure init --force`)")
    if not (d / "ca.pem").is_file():
        raise SecurityError(f"no credentials in {d} (run `elle secure init`)")
    revoked = revoked_identities(d)
    if name not in revoked:
        old_umask = os.umask(0o077)
        try:
            with open(d / REVOKED_FILE, "a") as fh:
                fh.write(name + "\n")
        finally:
            os.umask(old_umask)
        os.chmod(d / REVOKED_FILE, 0o600)
    gone = []
    for p in (d / f"{name}.pem", d / f"{name}.key"):
        if p.exists():
            p.unlink()
            gone.append(p)
    return gone


def default_dir() -> Path:
    """Where `elle secure init` writes by default: ``$ELLE_SECURE_DIR`` or
    ``$XDG_CONFIG_HOME/elle/secure`` (``~/.config/elle/secure``)."""
    if os.environ.get("ELLE_SECURE_DIR"):
        return Path(os.environ["ELLE_SECURE_DIR"]).expanduser()
    base = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    return base / "elle" / "secure"


class SecurityError(RuntimeError):
    """Credentials missing, unreadable or too open; a listen endpoint the stack refuses."""


# -- credentials ------------------------------------------------------------------------------------
class Credentials(BaseModel):
    """Which certificate a session presents: ``<dir>/<identity>.pem`` / ``.key``, verified
    against (and verifying with) ``<dir>/ca.pem``."""

    dir: str
    identity: str = Field(pattern=r"^[A-Za-z0-9_\-]+$")

    @property
    def ca(self) -> Path:
        return Path(self.dir) / "ca.pem"

    @property
    def cert(self) -> Path:
        return Path(self.dir) / f"{self.identity}.pem"

    @property
    def key(self) -> Path:
        return Path(self.dir) / f"{self.identity}.key"

    @classmethod
    def from_env(cls, default_identity: str | None = None) -> "Credentials | None":
        """``$ELLE_SECURE_DIR`` + ``$ELLE_IDENTITY`` (or ``default_identity``), None when the
        directory is not set (a plain, loopback session)."""
        d = os.environ.get("ELLE_SECURE_DIR")
        ident = os.environ.get("ELLE_IDENTITY") or default_identity
        if not d or not ident:
            return None
        return cls(dir=str(Path(d).expanduser()), identity=ident)

    def check(self) -> None:
        """Raise `SecurityError` with a readable reason unless the files exist and the key is
        readable by its owner only."""
        for p in (self.ca, self.cert, self.key):
            if not p.is_file():
                raise SecurityError(f"{p} is missing: run `elle secure init --dir {self.dir}` (identity {self.identity!r})")
        mode = stat.S_IMODE(self.key.stat().st_mode)
        if mode & 0o077:
            raise SecurityError(f"{self.key} is readable by others (mode {mode:o}); chmod 600 it")

    def zenoh_settings(self, mode: str) -> dict[str, Any]:
        """Config paths -> values for a session of ``mode`` (router: listens with mTLS; client or
        peer: connects with its certificate)."""
        self.check()
        tls = "transport/link/tls"
        out: dict[str, Any] = {f"{tls}/root_ca_certificate": str(self.ca), f"{tls}/enable_mtls": True,
                               f"{tls}/verify_name_on_connect": True}
        if mode == "router":
            out[f"{tls}/listen_certificate"] = str(self.cert)
            out[f"{tls}/listen_private_key"] = str(self.key)
        else:
            out[f"{tls}/connect_certificate"] = str(self.cert)
            out[f"{tls}/connect_private_key"] = str(self.key)
        return out


def _openssl(*args: str, cwd: Path) -> None:
    exe = shutil.which("openssl")
    if exe is None:
        raise SecurityError("the openssl command is not installed (apt-get install openssl)")
    r = subprocess.run([exe, *args], cwd=cwd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SecurityError(f"openssl {args[0]} failed: {r.stderr.strip()[-500:]}")


def _san(hosts: Iterable[str]) -> str:
    names = []
    for h in hosts:
        try:
            ipaddress.ip_address(h)
            names.append(f"IP:{h}")
        except ValueError:
            names.append(f"DNS:{h}")
    return ",".join(dict.fromkeys(names))


def init_credentials(directory: str | Path, identities: Iterable[str] = (), hosts: Iterable[str] = (),
                     *, days: int = 365, force: bool = False) -> list[Path]:
    """A dev CA and one certificate per identity (the six services, operator, eval, router)
    under ``directory`` (mode 0700, every file 0600), made with the ``openssl`` command.

    The router's certificate is a server certificate for ``localhost``, ``127.0.0.1``, ``::1`` and
    ``hosts`` (the addresses clients connect to); the others are client certificates (a service's
    certificate cannot serve as the router's). An existing CA is reused (new identities join the
    same stack) unless ``force``. Returns the files written."""
    d = Path(directory).expanduser()
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    names = list(dict.fromkeys([ROUTER, *SERVICE_IDENTITIES, *CLIENT_IDENTITIES, *identities]))
    for n in names:
        Credentials(dir=str(d), identity=n)  # validates the name
    if force:
        (d / REVOKED_FILE).unlink(missing_ok=True)  # a new CA: every old certificate stops verifying
    else:
        again = sorted(set(identities) & revoked_identities(d))
        if again:
            raise SecurityError(f"{', '.join(again)} revoked under this CA (its old copies would get back in): "
                                "pick another name, or make a new CA with --force")
        names = [n for n in names if n not in revoked_identities(d)]  # a revoked fixed identity stays out
    written: list[Path] = []
    old_umask = os.umask(0o077)
    try:
        if force or not (d / "ca.pem").exists() or not (d / "ca.key").exists():
            _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
                     "-keyout", "ca.key", "-out", "ca.pem", "-days", str(days), "-subj", f"/CN={CA_NAME}",
                     "-addext", "basicConstraints=critical,CA:TRUE",
                     "-addext", "keyUsage=critical,keyCertSign,cRLSign", cwd=d)
            written += [d / "ca.key", d / "ca.pem"]
        with tempfile.TemporaryDirectory(dir=d) as tmp:
            t = Path(tmp)
            for n in names:
                ext = t / f"{n}.ext"
                lines = ["basicConstraints=critical,CA:FALSE", "keyUsage=critical,digitalSignature"]
                if n == ROUTER:
                    lines += ["extendedKeyUsage=serverAuth",
                              f"subjectAltName={_san(['localhost', '127.0.0.1', '::1', *hosts])}"]
                else:
                    lines += ["extendedKeyUsage=clientAuth"]
                ext.write_text("\n".join(lines) + "\n")
                _openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
                         "-keyout", f"{n}.key", "-out", str(t / f"{n}.csr"), "-subj", f"/CN={n}", cwd=d)
                _openssl("x509", "-req", "-in", str(t / f"{n}.csr"), "-CA", "ca.pem", "-CAkey", "ca.key",
                         "-CAcreateserial", "-out", f"{n}.pem", "-days", str(days), "-extfile", str(ext), cwd=d)
                written += [d / f"{n}.key", d / f"{n}.pem"]
    finally:
        os.umask(old_umask)
    for p in d.iterdir():
        if p.is_file():
            os.chmod(p, 0o600)
    return written


# -- access control ---------------------------------------------------------------------------------
PUT = ["put", "delete"]
READ = ["declare_subscriber"]
LIVE_READ = ["declare_liveliness_subscriber", "liveliness_query"]


def _rule(rid: str, messages: list[str], flows: list[str], keys: Iterable[str], permission: str = "allow") -> dict:
    return {"id": rid, "messages": messages, "flows": flows, "permission": permission,
            "key_exprs": sorted(dict.fromkeys(keys))}


def writes_of(io: Any, service: str) -> dict[str, list[str]]:
    """What a service may write, relative to the namespace, from its `ServiceIO` (None: the
    runtime's keys only): ``put`` keys, ``serve`` keys (declare queryable, receive queries,
    reply), ``call`` keys (queries), ``token`` keys (liveliness)."""
    out = {"put": [f"{service}/heartbeat", f"{service}/lease_alive"], "serve": [], "call": [], "token": [f"live/{service}"]}
    if io is not None:
        out["put"] += io.templates("out")
        out["serve"] += io.templates("serves")
        out["call"] += io.templates("calls")
    return {k: sorted(dict.fromkeys(v)) for k, v in out.items()}


OPERATOR_PUTS = ("interface/click/in", "interface/click/request", "interface/listen", "sim/laser_pointer",
                 "hw/estop/release")
"""What the person's console (and the eval, which plays the person) may publish besides the estop."""
CONTROL_QUERIES = ("supervisor/**", "sim/reset", "sim/snapshot")
"""The stack's control queries: the operator's (and eval's) only."""
OPERATOR_EXCLUDED_CALLS = ("hw/lease",)
"""Served keys the operator may not call: the actuator leases are the services' (a console that
took the base's lease would lock navigation out)."""
ESTOP = "hw/estop"


def access_control(namespace: str, services: Mapping[str, Any], *, operators: Iterable[str] = (),
                   revoked: Iterable[str] = ()) -> dict:
    """Zenoh's ``access_control`` section for a stack: ``services`` maps each service identity to
    its `ServiceIO` (or None); ``operators``: more operator consoles (``operator-<device>``);
    ``revoked``: identities that get no subject at all. Default deny; see the module docstring."""
    ns = namespace.rstrip("/")
    gone = set(revoked)
    clients = [c for c in dict.fromkeys([*CLIENT_IDENTITIES, *(o for o in operators if is_operator_identity(o))])
               if c not in gone]

    def q(keys: Iterable[str]) -> list[str]:
        return [f"{ns}/{k}" for k in keys]

    rules: list[dict] = []
    subjects: list[dict] = []
    policies: list[dict] = []
    everyone = [s for s in services if s not in gone] + clients
    # reading, for every authenticated identity (eval-only outputs are denied below to all others)
    rules.append(_rule("read", READ, ["ingress"], q(["**"])))
    # egress declarations too: a publisher's matching status (the sim renders a camera only while
    # someone subscribes) needs the router to forward the subscriber's declaration
    rules.append(_rule("receive", PUT + ["reply", "liveliness_token", "declare_subscriber", "declare_queryable",
                                         "declare_liveliness_subscriber", "liveliness_query"], ["egress"], q(["**"])))
    rules.append(_rule("liveliness-read", LIVE_READ, ["ingress"], q(["**"])))
    rules.append(_rule("estop-engage", ["put"], ["ingress"], q([ESTOP])))
    # what services declare eval-only (the sim's ground truth): the eval's, nobody else's, even
    # through a `**` subscription (denied sample by sample on the way out)
    secret = sorted({k for io in services.values() if io is not None for k in getattr(io, "eval_only", ())})
    if secret:
        rules.append(_rule("not-eval-only", READ + ["query"], ["ingress"], q(secret), "deny"))
        rules.append(_rule("not-eval-only-out", PUT + ["reply"], ["egress"], q(secret), "deny"))
        rules.append(_rule("eval-only", READ + ["query"], ["ingress"], q(secret)))
    all_served: list[str] = []
    for name, io in services.items():
        w = writes_of(io, name)
        all_served += w["serve"]
        if name in gone:  # revoked: no subject, so a session with its certificate gets nothing
            continue
        rules.append(_rule(f"{name}-put", PUT, ["ingress"], q(w["put"])))
        rules.append(_rule(f"{name}-token", ["liveliness_token"], ["ingress"], q(w["token"])))
        own = [f"{name}-put", f"{name}-token"]
        if w["serve"]:
            rules.append(_rule(f"{name}-serve", ["declare_queryable", "reply"], ["ingress"], q(w["serve"])))
            rules.append(_rule(f"{name}-serve-in", ["query"], ["egress"], q(w["serve"])))
            own += [f"{name}-serve", f"{name}-serve-in"]
        if w["call"]:
            rules.append(_rule(f"{name}-call", ["query"], ["ingress"], q(w["call"])))
            own.append(f"{name}-call")
        subjects.append({"id": name, "cert_common_names": [name]})
        policies.append({"id": f"{name}-policy", "subjects": [name], "rules": own})
    operator_calls = [k for k in dict.fromkeys(all_served) if k not in OPERATOR_EXCLUDED_CALLS]
    rules.append(_rule("operator-put", PUT, ["ingress"], q(OPERATOR_PUTS)))
    rules.append(_rule("operator-call", ["query"], ["ingress"], q(list(CONTROL_QUERIES) + operator_calls)))
    for ident in clients:
        subjects.append({"id": ident, "cert_common_names": [ident]})
    if clients:
        policies.append({"id": "operator-policy", "subjects": clients, "rules": ["operator-put", "operator-call"]})
    policies.append({"id": "everyone", "subjects": everyone,
                     "rules": ["read", "receive", "liveliness-read", "estop-engage"]})
    if secret:
        policies.append({"id": "eval-only-denied", "subjects": [i for i in everyone if i != EVAL],
                         "rules": ["not-eval-only", "not-eval-only-out"]})
        if EVAL in clients:
            policies.append({"id": "eval-only-allowed", "subjects": [EVAL], "rules": ["eval-only"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


# -- listening --------------------------------------------------------------------------------------
def endpoint_host(endpoint: str) -> tuple[str, str]:
    """``("tcp", "127.0.0.1")`` from ``tcp/127.0.0.1:7447`` (IPv6 in brackets)."""
    proto, _, rest = endpoint.partition("/")
    rest = rest.split("#", 1)[0].split("?", 1)[0]
    if rest.startswith("["):
        host = rest[1:rest.index("]")]
    else:
        host = rest.rsplit(":", 1)[0]
    return proto, host


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_listen(endpoints: Iterable[str], *, secure: bool, allow_insecure: bool = False) -> list[str]:
    """Raise `SecurityError` for a router endpoint the stack may not listen on; return the
    warnings to log loudly. A secure stack listens on ``tls/`` only (anything else would let a
    client in without a certificate). A plain stack listens on loopback only, unless
    ``allow_insecure`` (then every other endpoint is a warning)."""
    warnings: list[str] = []
    for ep in endpoints:
        proto, host = endpoint_host(ep)
        if secure:
            if proto != "tls":
                raise SecurityError(f"the secure stack listens on tls/ endpoints only, not {ep!r}")
            continue
        if proto not in ("tcp", "udp", "tls", "quic", "ws") or is_loopback(host):
            continue
        if not allow_insecure:
            raise SecurityError(
                f"{ep!r} listens beyond loopback without authentication: anyone who reaches it could drive the "
                f"robot. Use the secure stack (`elle secure init`, then `elle up --secure`), or pass "
                f"--insecure-listen to do it anyway")
        warnings.append(f"INSECURE: the router listens on {ep} with no authentication, access control or "
                        f"encryption (--insecure-listen): anyone who reaches it can drive the robot")
    return warnings


# -- confinement ------------------------------------------------------------------------------------
def confine(path: str | Path, roots: Iterable[str | Path], *, base: str | Path | None = None, what: str = "path") -> Path:
    """``path`` resolved (symlinks and ``..`` followed; relative ones against ``base``, else the
    first root), if it lies inside one of ``roots``; else ValueError with a reason."""
    roots_r = [Path(r).expanduser().resolve() for r in roots]
    if not roots_r:
        raise ValueError(f"no folder is configured for {what}s")
    p = Path(path).expanduser()
    if not p.is_absolute():
        p = Path(base or roots_r[0]) / p
    p = p.resolve()
    for r in roots_r:
        if p == r or p.is_relative_to(r):
            return p
    raise ValueError(f"{what} {str(path)!r} is outside the allowed folders ({', '.join(str(r) for r in roots_r)})")
