"""``elle secure init``: the secure stack's dev CA and one certificate per identity.

    elle secure init                         # ~/.config/elle/secure (or $ELLE_SECURE_DIR)
    elle secure init --dir /etc/elle/secure --host 10.0.0.2 --host robot.local
    elle secure show [--dir DIR]             # the identities there and where the router's cert is valid
    elle secure init --identity operator-tablet   # another operator console (the operator's rights)
    elle secure revoke operator-tablet       # its certificate gets nothing from the next router start on

Nothing secret is committed: every run makes its own CA (reused on a second run, so identities
can be added; ``--force`` makes a new one). The folder is 0700, every file 0600.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path


def cmd_init(args: argparse.Namespace) -> int:
    from services.common.security import SecurityError, default_dir, init_credentials

    d = Path(args.dir).expanduser() if args.dir else default_dir()
    try:
        written = init_credentials(d, args.identity or (), args.host or (), days=args.days, force=args.force)
    except (SecurityError, ValueError, OSError) as exc:
        print(f"elle secure init: {exc}", file=sys.stderr)
        return 2
    names = sorted({p.stem for p in written if p.suffix == ".pem" and p.stem != "ca"})
    print(f"wrote {len(written)} files to {d} (0600): identities {', '.join(names)}")
    print(f"  run the stack:  elle up --secure --secure-dir {d}")
    print(f"  talk to it:     ELLE_SECURE_DIR={d} ELLE_CONNECT=tls/127.0.0.1:7447 elle status")
    return 0


def cmd_revoke(args: argparse.Namespace) -> int:
    from services.common.security import SecurityError, default_dir, revoke_identity

    d = Path(args.dir).expanduser() if args.dir else default_dir()
    try:
        gone = revoke_identity(d, args.name)
    except (SecurityError, ValueError, OSError) as exc:
        print(f"elle secure revoke: {exc}", file=sys.stderr)
        return 2
    print(f"revoked {args.name} in {d}/revoked.txt" + (f"; deleted {', '.join(p.name for p in gone)}" if gone else ""))
    print("  the router applies it when it next starts (`elle down`, then `elle up --secure`): from then on a "
          "session with a copy of that certificate gets nothing")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from services.common.security import default_dir

    d = Path(args.dir).expanduser() if args.dir else default_dir()
    if not (d / "ca.pem").is_file():
        print(f"elle secure show: no credentials in {d} (run `elle secure init`)", file=sys.stderr)
        return 1
    for pem in sorted(d.glob("*.pem")):
        r = subprocess.run(["openssl", "x509", "-in", str(pem), "-noout", "-subject", "-enddate", "-ext", "subjectAltName"],
                           capture_output=True, text=True)
        info = " ".join(line.strip() for line in r.stdout.splitlines() if line.strip() and "X509v3" not in line)
        print(f"{pem.stem:<14} {info}")
    from services.common.security import revoked_identities

    for name in sorted(revoked_identities(d)):
        print(f"{name:<14} revoked")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("secure", help="the secure stack's credentials (a dev CA, a certificate per identity)")
    ss = s.add_subparsers(dest="secure_command", required=True)
    i = ss.add_parser("init", help="make a dev CA and a certificate per identity (openssl), files 0600")
    i.add_argument("--dir", help="folder (default $ELLE_SECURE_DIR or ~/.config/elle/secure)")
    i.add_argument("--host", action="append", help="an address or name clients reach the router at (besides loopback)")
    i.add_argument("--identity", action="append", help="an extra identity (a service of your own stack)")
    i.add_argument("--days", type=int, default=365)
    i.add_argument("--force", action="store_true", help="a new CA even if one is there (every certificate is remade)")
    i.set_defaults(fn=cmd_init)
    sh = ss.add_parser("show", help="the identities in a credentials folder")
    sh.add_argument("--dir")
    sh.set_defaults(fn=cmd_show)
    r = ss.add_parser("revoke", help="revoke an identity: listed in revoked.txt, its certificate and key deleted; "
                      "the access control gives it nothing from the router's next start")
    r.add_argument("name")
    r.add_argument("--dir")
    r.set_defaults(fn=cmd_revoke)
