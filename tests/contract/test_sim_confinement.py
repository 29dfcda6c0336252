"""The sim writes snapshots and reads scenario files only inside their folders (issue 14 item 6):
`sim/snapshot out_dir` outside the run folder / `snapshot_dirs` and `sim/reset scenario=` outside
services/sim/scenarios / `scenario_dirs` are refused with a reason, and nothing is written."""

from __future__ import annotations

import shutil

from schemas.common import Ack
from schemas.sim import ResetRequest, SnapshotReply, SnapshotRequest
from services.common.bus import QueryError
from services.sim.scenario import SCENARIO_DIR
from tests.harness import ServiceUnderTest


async def refused(bus, key, req, model, timeout: float = 30.0) -> str:
    try:
        await bus.query(key, req, model, timeout=timeout)
    except QueryError as exc:
        return exc.reason
    raise AssertionError(f"{key} {req!r} was not refused")


async def test_snapshots_and_scenarios_stay_in_their_folders(router, namespace, tmp_path):
    allowed, run_dir, outside = tmp_path / "allowed", tmp_path / "run", tmp_path / "outside"
    scenarios = tmp_path / "scenarios"
    for d in (allowed, run_dir, outside, scenarios):
        d.mkdir()
    shutil.copy(SCENARIO_DIR / "empty_chair.toml", scenarios / "mine.toml")
    shutil.copy(SCENARIO_DIR / "empty_chair.toml", outside / "evil.toml")
    cfg = {"speed": 1.0, "cameras": ["omni"], "snapshot_dirs": [str(allowed)], "scenario_dirs": [str(scenarios)]}
    async with router.bus(namespace) as bus, ServiceUnderTest("sim", router, namespace, config=cfg, start_timeout_s=60,
                                                           env={"MUJOCO_GL": "egl", "ELLE_RUN_DIR": str(run_dir)}):
        k = bus.keys
        for bad in (str(outside), "/etc/elle-snap", str(allowed / ".." / "outside"), "../../tmp", "runs/x"):
            reason = await refused(bus, k.sim_snapshot, SnapshotRequest(out_dir=bad, cameras=["omni"]), SnapshotReply)
            assert "outside the allowed folders" in reason, reason
        assert list(outside.iterdir()) == [p for p in outside.iterdir() if p.name == "evil.toml"]
        rep = await bus.query(k.sim_snapshot, SnapshotRequest(out_dir=str(run_dir / "snaps"), cameras=["omni"]),
                              SnapshotReply, timeout=60)
        assert rep.paths and all(p.startswith(str(run_dir)) for p in rep.paths)

        for bad in (str(outside / "evil.toml"), "/etc/passwd.toml", str(scenarios / ".." / "outside" / "evil.toml")):
            reason = await refused(bus, k.sim_reset, ResetRequest(scenario=bad), Ack)
            assert "outside the allowed folders" in reason, reason
        ack = await bus.query(k.sim_reset, ResetRequest(scenario=str(scenarios / "mine.toml")), Ack, timeout=60)
        assert ack.ok, ack.reason
        ack = await bus.query(k.sim_reset, ResetRequest(scenario="phone_on_table"), Ack, timeout=60)
        assert ack.ok and "phone_on_table" in ack.reason
