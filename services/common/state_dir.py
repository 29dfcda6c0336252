"""Where a service keeps what must outlive its process (the sim's clock promise and estop latch,
the interface's pending click request).

In order: the service's configured ``state_dir``; the supervisor's run folder
(``$ELLE_RUN_DIR``); else a folder of this stack's own in the temp folder, named by the Zenoh
namespace and the router endpoints the process joins (``<tmp>/elle-<uid>/state/<ns>-<hash>``),
so that a sim restarted by hand (no supervisor) still never sends time backwards and still starts
with a latched estop engaged (issue 14 item 4). Two stacks share it only if they share the
namespace and the router, i.e. the same clients. The folder is made private (0700); one that
another user owns or may write is not used (its files could forge a clock promise or release a
latch): then nothing is persisted, and the reason is logged.
"""

from __future__ import annotations

import hashlib
import logging
import os
import stat
import tempfile
from pathlib import Path

log = logging.getLogger("elle.state")


def default_state_dir(namespace: str, endpoints: list[str]) -> Path:
    """``<tmp>/elle-<uid>/state/<namespace>-<10 hex of the sorted endpoints>``."""
    digest = hashlib.sha1("\n".join(sorted(endpoints)).encode()).hexdigest()[:10]
    return Path(tempfile.gettempdir()) / f"elle-{os.getuid()}" / "state" / f"{namespace}-{digest}"


def _private(path: Path) -> str | None:
    """Make ``path`` (and its parents under the temp folder) if needed; None if it is ours and
    private, else why not."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        for p in (path, path.parent, path.parent.parent):
            st = p.stat()
            if st.st_uid != os.getuid():
                return f"{p} belongs to uid {st.st_uid}"
            if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
                return f"{p} is writable by others"
    except OSError as exc:
        return str(exc)
    return None


def resolve_state_dir(configured: str, namespace: str, endpoints: list[str]) -> Path | None:
    """The folder to persist in (see the module's doc); None if none can be used safely."""
    if configured:
        return Path(configured)
    if os.environ.get("ELLE_RUN_DIR"):
        return Path(os.environ["ELLE_RUN_DIR"])
    path = default_state_dir(namespace, endpoints)
    why = _private(path)
    if why is not None:
        log.error("no state folder: %s; the clock and the estop latch will not survive a restart", why)
        return None
    return path
