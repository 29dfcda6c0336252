"""``python -m services.sim``: EL-E's simulated hardware on the bus (see service.py)."""

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

from services.common.service import run_service  # noqa: E402
from services.sim.service import SimService  # noqa: E402

if __name__ == "__main__":
    sys.exit(run_service(SimService))
