"""EL-E's simulated hardware (MuJoCo). Headless rendering defaults to EGL (no display here)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
