"""`python -m services.manipulation`: the manipulation service (issue 11)."""

import sys

from services.common.service import run_service
from services.manipulation.service import ManipulationService

if __name__ == "__main__":
    sys.exit(run_service(ManipulationService))
