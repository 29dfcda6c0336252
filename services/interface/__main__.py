"""``python -m services.interface``: laser-pointer clicks, clicks from any client, faces."""

import sys

from services.common.service import run_service
from services.interface.service import InterfaceService

if __name__ == "__main__":
    sys.exit(run_service(InterfaceService))
