"""`python -m services.executive`: a placeholder until the executive issue lands (liveliness + heartbeat)."""

import sys

from services.common.placeholder import placeholder

if __name__ == "__main__":
    sys.exit(placeholder("executive"))
