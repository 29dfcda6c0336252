"""A test service that takes the arm's lease and sends it toward a far target (and the zenither's,
with ``zenither_m``), then just lives: ``python -m tests.helpers.arm_mover``. Killing it
mid-motion shows what a dead owner leaves."""

from __future__ import annotations

import sys

import numpy as np
from pydantic import BaseModel

from schemas.hw import ArmCmd, ZenitherCmd
from services.common.lease import Lease
from services.common.service import Service, run_service


class MoverConfig(BaseModel):
    target_rad: list[float] = [1.2, 0.8, -1.0, 0.6, 1.0]
    speed_radps: float = 0.6
    zenither_m: float | None = None  # also send the carriage there (None: the arm only)


class ArmMover(Service):
    name = "mover"
    Config = MoverConfig

    async def setup(self) -> None:
        self.pub = self.bus.publisher(self.keys.arm_cmd, ArmCmd)
        self.spawn(self._go(), name="go")

    async def _go(self) -> None:
        cfg: MoverConfig = self.config
        self.lease = await Lease(self.bus, self.clock, self.name, ["arm"] + (["zenither"] if cfg.zenither_m is not None else [])).acquire()
        if cfg.zenither_m is not None:
            self.bus.publish(self.keys.zenither_cmd, ZenitherCmd(header=self.header(), height_m=cfg.zenither_m,
                                                                 lease_id=self.lease.id("zenither")))
        self.pub.put(ArmCmd(header=self.header(), positions_rad=np.asarray(cfg.target_rad, float),
                            max_speed_radps=cfg.speed_radps, lease_id=self.lease.id("arm")))
        self.log.info("arm commanded")


if __name__ == "__main__":
    sys.exit(run_service(ArmMover))
