"""`python -m services.manipulation`: a placeholder until the manipulation issue lands (liveliness + heartbeat)."""

import sys

from services.common.placeholder import placeholder

if __name__ == "__main__":
    sys.exit(placeholder("manipulation"))
