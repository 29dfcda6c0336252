"""Benchmarks behind ``elle bench <name> [--json]``: each module ``eval.bench.<name>`` has
``run(argv: list[str]) -> dict`` and optionally ``report(dict) -> str`` (the text without --json).

    bus          Bus vs raw Zenoh latency and throughput (a loopback router, an echo process)
    lanes        a 50 Hz state beside camera frames to a slow consumer: one Zenoh priority vs the Bus's lanes
    sim          the engine's real-time factor in-process and through the service
    perception   the 001 sec 4.2 pipeline on ~42k and ~64k point clouds (sim or synthetic)
    grasp-point  the overhead grasp point's distance from the object (25 objects), with/without the veil filter
    interface    laser-click accuracy and latency against the sim's truth (a local stack)
"""
