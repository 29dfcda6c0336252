"""`python -m services.executive`: the Clickable World executive (services/executive/README.md)."""

import sys

from services.common.service import run_service
from services.executive.service import ExecutiveService

if __name__ == "__main__":
    sys.exit(run_service(ExecutiveService))
