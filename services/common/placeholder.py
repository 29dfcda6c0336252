"""A service that only lives: liveliness token and heartbeat, no keys of its own.

It stands in for a service whose issue has not been done yet, so that a stack of all six
comes up, can be watched with ``elle status`` and shows restarts and clean stops.
``--set crash_after_s=2`` makes it exit with code 3 after that long (supervisor tests).
"""

from __future__ import annotations

import sys

from pydantic import BaseModel, ConfigDict, Field

from services.common.service import Service, run_service


class PlaceholderConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")  # an unknown key is an error, not silently ignored
    crash_after_s: float | None = Field(None, gt=0, description="exit with code 3 after this many wall seconds")
    ignore_sigterm: bool = Field(False, description="ignore SIGTERM (to test the supervisor's kill)")


def placeholder(name: str, argv: list[str] | None = None) -> int:
    class Placeholder(Service):
        __doc__ = f"Placeholder for the {name} service (liveliness and heartbeat only)."
        Config = PlaceholderConfig

        async def setup(self) -> None:
            import asyncio
            import os
            import signal

            if self.config.ignore_sigterm:
                asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, lambda: None)
            if self.config.crash_after_s:
                async def crash() -> None:
                    await asyncio.sleep(self.config.crash_after_s)
                    self.log.error("crashing on purpose (crash_after_s)")
                    os._exit(3)

                self.spawn(crash(), name="crash")

    Placeholder.name = name
    return run_service(Placeholder, argv)


if __name__ == "__main__":
    sys.exit(placeholder(sys.argv[1] if len(sys.argv) > 1 else "placeholder", sys.argv[2:]))
