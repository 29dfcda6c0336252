"""`python -m services.navigation`: a placeholder until the navigation issue lands (liveliness + heartbeat)."""

import sys

from services.common.placeholder import placeholder

if __name__ == "__main__":
    sys.exit(placeholder("navigation"))
