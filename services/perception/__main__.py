"""``python -m services.perception``: tilting-laser scans and the papers' features on the bus."""

import sys

from services.common.service import run_service
from services.perception.service import PerceptionService

if __name__ == "__main__":
    sys.exit(run_service(PerceptionService))
