"""``elle sim ...``: talk to a running sim.

    elle sim snapshot [--out runs/snapshots]   PNGs from the chase camera and the robot's cameras
    elle sim reset phone_on_table [--seed 3]   load a scenario
    elle sim pointer 2.0 0.1 0.72 | off        the simulated user's laser pointer (world frame)
    elle sim laser-profile [--json] [--plot docs/laser_model.png]
                                               the laser model's sigma / bias / detection per material,
                                               range and incidence, with its sources (no sim needed)
"""

from __future__ import annotations

import argparse
import asyncio
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="talk to the running sim (snapshot, reset, laser pointer)")
    ss = p.add_subparsers(dest="sim_command", required=True)
    s = ss.add_parser("snapshot", help="write PNGs of the scene and the robot's cameras")
    s.add_argument("--out", default="runs/snapshots")
    s.set_defaults(fn=_snapshot)
    s = ss.add_parser("reset", help="load a scenario")
    s.add_argument("scenario")
    s.add_argument("--seed", type=int, default=None, help="overrides the scenario's seed")
    s.set_defaults(fn=_reset)
    s = ss.add_parser("pointer", help="aim the simulated user's laser pointer at a world point, or 'off'")
    s.add_argument("xyz", nargs="+", help="X Y Z in world (m), or off")
    s.set_defaults(fn=_pointer)
    s = ss.add_parser("laser-profile", help="the sourced laser model's noise and bias per material, range, incidence")
    s.add_argument("--json", action="store_true")
    s.add_argument("--ranges", type=float, nargs="+", default=[0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0], help="ranges (m)")
    s.add_argument("--incidences", type=float, nargs="+", default=[0.0, 45.0, 70.0, 85.0], help="incidence angles (deg)")
    s.add_argument("--plot", default=None, metavar="PNG", help="also draw the figure (needs the 'tools' extra: matplotlib)")
    s.set_defaults(fn=_laser_profile)


def _run(args, coro_fn) -> int:
    from services.common.client import with_bus

    return asyncio.run(with_bus(args, coro_fn))


def _snapshot(args) -> int:
    from schemas.sim import SnapshotReply, SnapshotRequest
    from services.common.bus import QueryError

    async def go(bus) -> int:
        try:
            rep = await bus.query(bus.keys.sim_snapshot, SnapshotRequest(out_dir=args.out), SnapshotReply, timeout=30)
        except QueryError as exc:
            print(f"elle sim snapshot: {exc.reason}", file=sys.stderr)
            return 1
        print(f"sim time {rep.sim_time_s:.2f} s:")
        for p in rep.paths:
            print(f"  {p}")
        return 0

    return _run(args, go)


def _reset(args) -> int:
    from schemas.common import Ack
    from schemas.sim import ResetRequest
    from services.common.bus import QueryError

    async def go(bus) -> int:
        try:
            ack = await bus.query(bus.keys.sim_reset, ResetRequest(scenario=args.scenario, seed=args.seed), Ack, timeout=60)
        except QueryError as exc:
            print(f"elle sim reset: {exc.reason}", file=sys.stderr)
            return 1
        print(ack.reason)
        return 0

    return _run(args, go)


def _pointer(args) -> int:
    from schemas.sim import LaserPointerCmd

    import math

    if args.xyz == ["off"]:
        cmd = LaserPointerCmd(on=False)
    elif len(args.xyz) == 3:
        try:
            xyz = tuple(float(v) for v in args.xyz)
        except ValueError:
            xyz = ()
        if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
            print(f"elle sim pointer: X Y Z must be finite numbers (m, world), not {' '.join(args.xyz)}", file=sys.stderr)
            return 2
        cmd = LaserPointerCmd(on=True, target_world_m=xyz)
    else:
        print("elle sim pointer: give X Y Z or off", file=sys.stderr)
        return 2

    async def go(bus) -> int:
        bus.publish(bus.keys.sim_laser_pointer, cmd)
        await asyncio.sleep(0.1)
        print("laser pointer " + (f"on at {cmd.target_world_m}" if cmd.on else "off"))
        return 0

    return _run(args, go)


def _laser_profile(args) -> int:
    import json

    from services.sim.laser_model import SOURCES, LaserConfig, profile_table

    p = LaserConfig().sourced
    rows = profile_table(p, tuple(args.ranges), tuple(args.incidences))
    if args.json:
        print(json.dumps({"profile": "sourced", "parameters": p.model_dump(), "rows": rows, "sources": SOURCES}, indent=1))
    else:
        print(laser_profile_report(rows, p))
    if args.plot:
        plot_laser_profile(args.plot, p)
        print(f"wrote {args.plot}", file=sys.stderr)
    return 0


def laser_profile_report(rows: list[dict], p) -> str:
    from services.sim.laser_model import MATERIAL_NOTES, SOURCES, min_power
    from services.sim.materials import Material

    ranges = sorted({r["range_m"] for r in rows})
    out = ["UTM-30LX, profile 'sourced' (services/sim/laser_model.py; docs/laser_model.md): one echo filling the beam's",
           "footprint. sigma = 1-sigma range noise, bias = range walk (+ reads long), both mm; p = detection probability.",
           f"Detection floor P_min = {min_power(p):.2e} (reflectance / m^2); mixed pixels within {p.pulse_blend_m:.2f} m; "
           f"footprint {p.exit_diameter_m * 1e3:.0f} mm + {p.divergence_rad * 1e3:.1f} mrad.", ""]
    head = "material     inc  " + "".join(f"{r:>14.1f} m" for r in ranges)
    out.append(head)
    out.append("                  " + "".join(f"{'sig/bias  p':>16s}" for _ in ranges))
    for m in Material:
        for inc in sorted({r["incidence_deg"] for r in rows}):
            cells = []
            for rng in ranges:
                r = next(x for x in rows if x["material"] == m.name.lower() and x["incidence_deg"] == inc and x["range_m"] == rng)
                if r["sigma_m"] is None:
                    cells.append(f"{'no echo':>16s}")
                else:
                    cells.append(f"{r['sigma_m'] * 1e3:6.1f}/{r['bias_m'] * 1e3:4.1f} {r['p_detect']:4.2f}")
            out.append(f"{m.name.lower():11s} {inc:4.0f}  " + "".join(f"{c:>16s}" for c in cells))
        out.append(f"{'':17s}({MATERIAL_NOTES[m]})")
    out += ["", "sources:"] + [f"  [{k}] {v}" for k, v in SOURCES.items()]
    return "\n".join(out)


def plot_laser_profile(path: str, p) -> None:
    """docs/laser_model.png: sigma and bias against range (normal incidence) and against incidence (1.5 m)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from services.sim.laser_model import WorstCaseLaser, detect_prob, echo_reflectance, range_bias, range_sigma
    from services.sim.materials import Material

    mats = [m for m in Material if m != Material.SPECULAR]
    r = np.linspace(0.2, 12.0, 200)
    inc = np.linspace(0.0, 88.0, 200)
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    for m in mats:
        e0 = float(echo_reflectance(p, np.array([int(m)]), np.array([1.0]))[0])
        pw = e0 / r ** 2
        ax[0, 0].plot(r, range_sigma(p, pw) * 1e3, label=m.name.lower())
        ax[1, 0].plot(r, detect_prob(p, pw), label=m.name.lower())
        e = echo_reflectance(p, np.full(inc.size, int(m)), np.cos(np.radians(inc)))
        pw = e / 1.5 ** 2
        ax[0, 1].plot(inc, range_sigma(p, pw) * 1e3, label=m.name.lower())
        ax[1, 1].plot(inc, range_bias(p, pw, np.full(inc.size, 1.5)) * 1e3, label=m.name.lower())
    wc = WorstCaseLaser()
    ax[0, 0].axhline(wc.sigma_near_m * 1e3, color="k", ls="--", lw=1, label="worst_case (datasheet bound)")
    ax[0, 0].set(xlabel="range (m), normal incidence", ylabel="1-sigma range noise (mm)", title="noise vs range")
    ax[0, 1].set(xlabel="incidence (deg), 1.5 m", ylabel="1-sigma range noise (mm)", title="noise vs incidence", yscale="log")
    ax[1, 0].set(xlabel="range (m), normal incidence", ylabel="P(detect)", title="detection vs range")
    ax[1, 1].set(xlabel="incidence (deg), 1.5 m", ylabel="walk bias (mm, + = reads long)", title="bias vs incidence")
    ax[1, 0].set_xlim(0, 12)
    for a in ax.ravel():
        a.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=8)
    fig.suptitle("Simulated Hokuyo UTM-30LX, profile 'sourced' (metal: no echo outside its 15 deg lobe; not drawn)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
