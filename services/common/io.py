"""A service's inputs and outputs, declared once (like dora's node descriptions).

Each service module declares a `ServiceIO`: the keys it subscribes to (with their message type,
queue policy and staleness bound), the keys it publishes, the queries it serves and calls, the
actions it serves and uses. Three things read that one declaration:

- the **Bus**, which refuses (in strict mode, ``ELLE_STRICT_IO=1``, which the test harness sets)
  or logs any subscription, publication or query on a key the declaration does not name, so the
  declaration cannot drift from the code;
- ``elle io <service>`` / `ServiceIO.markdown()`, which prints the keys table of the service's
  README; a test checks that each README holds exactly that table (between
  ``<!-- io:begin -->`` and ``<!-- io:end -->``);
- people: one place says what a service reads and writes.

Keys are written relative to the namespace (``hw/zenither/state``); ``*`` stands for one key
segment (``hw/cam/*/image``, ``navigation/cmd_vel/*``). The runtime's own keys (liveliness
tokens, the service's heartbeat and lease-alive beat, the sim clock every service follows) are implied.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from schemas.specs import ActionSpec, QuerySpec

Kind = Literal["in", "out", "serves", "calls"]


@dataclass(frozen=True)
class Port:
    """One key a service subscribes to (``in``) or publishes on (``out``)."""

    key: str
    model: type
    policy: str = ""  # inputs: "latest" or "fifo(n)"
    max_age_s: float | None = None  # inputs: the staleness bound (robot time), if it has one
    doc: str = ""


def _match(template: str, key: str) -> bool:
    t, k = template.split("/"), key.split("/")
    if "**" in t:
        i = t.index("**")
        return _match("/".join(t[:i]), "/".join(k[:i])) and len(k) >= i
    return len(t) == len(k) and all(a == "*" or a == b for a, b in zip(t, k))


@dataclass(frozen=True)
class ServiceIO:
    service: str
    inputs: tuple[Port, ...] = ()
    outputs: tuple[Port, ...] = ()
    serves: tuple[QuerySpec, ...] = ()
    calls: tuple[QuerySpec, ...] = ()
    actions: tuple[ActionSpec, ...] = ()  # served
    uses: tuple[ActionSpec, ...] = ()  # called as a client
    notes: tuple[str, ...] = field(default=())
    eval_only: tuple[str, ...] = ()
    """Outputs only the evaluation identity may read: the secure stack's access control denies
    every other identity their subscription, samples and queries (services.common.security)."""

    # -- what the bus checks ------------------------------------------------------------------
    def templates(self, kind: Kind) -> list[str]:
        from schemas.keys import Keys

        k = Keys("ns")

        def rel(key: str) -> str:
            return key[len("ns/"):]

        out: list[str] = []
        if kind == "in":
            out += [p.key for p in self.inputs]
            out += [rel(a.key(k, part, "*")) for a in self.uses for part in ("feedback", "result")]
            out += [rel(a.key(k, "status")) for a in self.uses]
            out += ["sim/clock"]
        elif kind == "out":
            out += [p.key for p in self.outputs]
            out += [rel(a.key(k, part, "*")) for a in self.actions for part in ("feedback", "result")]
            out += [rel(a.key(k, "status")) for a in self.actions]
            out += [f"{self.service}/heartbeat", f"{self.service}/lease_alive"]
        elif kind == "serves":
            out += [rel(q.key(k)) for q in self.serves]
            out += [rel(a.key(k, part)) for a in self.actions for part in ("goal", "cancel", "get_result")]
        elif kind == "calls":
            out += [rel(q.key(k)) for q in self.calls]
            out += [rel(a.key(k, part)) for a in self.uses for part in ("goal", "cancel", "get_result")]
        return out

    def allows(self, kind: Kind, key_rel: str) -> bool:
        """Whether the declaration covers ``kind`` on ``key_rel`` (memoised: the bus asks on
        every one-off publish and query)."""
        memo = self.__dict__.setdefault("_allows_memo", {})
        hit = memo.get((kind, key_rel))
        if hit is None:
            templates = self.__dict__.setdefault("_templates_memo", {})
            if kind not in templates:
                templates[kind] = self.templates(kind)
            hit = any(_match(t, key_rel) for t in templates[kind])
            if len(memo) < 4096:  # feedback/<goal_id> keys are many: bound the memo
                memo[(kind, key_rel)] = hit
        return hit

    # -- the README table -----------------------------------------------------------------------
    def markdown(self) -> str:
        rows = ["| key | kind | message | notes |", "|---|---|---|---|"]
        for p in self.inputs:
            bound = f"stale after {p.max_age_s:g} s (robot time)" if p.max_age_s is not None else ""
            notes = "; ".join(x for x in (p.policy, bound, p.doc) if x)
            rows.append(f"| `{p.key}` | in | `{p.model.__name__}` | {notes} |")
        for p in self.outputs:
            rows.append(f"| `{p.key}` | out | `{p.model.__name__}` | {p.doc} |")
        for q in self.serves:
            rows.append(f"| `{q.title}` | serves | `{q.Request.__name__}` -> `{q.Reply.__name__}` | {q.doc} |")
        for a in self.actions:
            rows.append(f"| `{a.service}/action/{a.name}` | action | `{a.Goal.__name__}` -> `{a.Feedback.__name__}`* -> "
                        f"`{a.Result.__name__}` | {a.doc} |")
        for q in self.calls:
            rows.append(f"| `{q.title}` | calls | `{q.Request.__name__}` -> `{q.Reply.__name__}` | {q.doc} |")
        for a in self.uses:
            rows.append(f"| `{a.service}/action/{a.name}` | uses | `{a.Goal.__name__}` -> `{a.Result.__name__}` | {a.doc} |")
        for n in self.notes:
            rows.append(f"| | | | {n} |")
        return "\n".join(rows) + "\n"


class UndeclaredKey(RuntimeError):
    """A service touched a key its `ServiceIO` does not declare (strict mode)."""


README_BEGIN = "<!-- io:begin (generated by `elle io {service}`; a test checks it) -->"
README_END = "<!-- io:end -->"


def service_io(name: str) -> ServiceIO | None:
    """The `ServiceIO` declared by ``services/<name>/io.py`` (None if it declares none)."""
    import importlib

    try:
        return importlib.import_module(f"services.{name}.io").IO
    except ModuleNotFoundError as exc:
        if exc.name != f"services.{name}.io":
            raise
        return None


def readme_with_io(text: str, name: str, io: ServiceIO) -> str:
    """A service README with its keys table (between the io markers) regenerated from ``io``."""
    block = f"{README_BEGIN.format(service=name)}\n{io.markdown()}{README_END}"
    if README_END in text and "<!-- io:begin" in text:
        head, rest = text.split("<!-- io:begin", 1)
        _, tail = rest.split(README_END, 1)
        return head + block + tail
    return text.rstrip("\n") + f"\n\n## Keys\n\n{block}\n"
