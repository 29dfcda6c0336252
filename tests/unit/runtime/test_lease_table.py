"""The driver's lease table (one owner per actuator), pure: robot and wall time passed in."""

from __future__ import annotations

from schemas.hw import LeaseRequest
from services.common.lease import LeaseTable


def req(actuator="zenither", op="acquire", holder="perception", lease_id="", ttl_s=2.0) -> LeaseRequest:
    return LeaseRequest(actuator=actuator, op=op, holder=holder, lease_id=lease_id, ttl_s=ttl_s)


def test_second_holder_is_refused_with_the_holders_name():
    t = LeaseTable()
    a = t.request(req(holder="manipulation"), now_s=0.0, wall_s=0.0)
    assert a.granted and a.lease_id
    b = t.request(req(holder="perception"), now_s=0.5, wall_s=0.5)
    assert not b.granted and b.holder == "manipulation" and "in use by manipulation" in b.reason


def test_commands_need_the_current_lease():
    t = LeaseTable()
    assert "no lease held" in t.check("tilt", "", 0.0, 0.0)
    a = t.request(req("tilt"), 0.0, 0.0)
    assert t.check("tilt", a.lease_id, 1.0, 1.0) is None
    assert "leased to perception" in t.check("tilt", "someone-else", 1.0, 1.0)
    assert t.refused_commands["tilt"] == 2


def test_lapse_needs_both_robot_and_wall_ttl():
    t = LeaseTable()
    a = t.request(req("base", ttl_s=1.0), 0.0, 0.0)
    # the sim ran 20x faster than the wall: 5 robot s but 0.25 wall s -> still held
    assert t.check("base", a.lease_id, 5.0, 0.25) is None
    assert t.expire(5.0, 0.25) == []
    # both passed: lapsed, and the actuator is reported for holding
    assert t.expire(5.0, 1.5) == ["base"]
    assert "no lease held" in t.check("base", a.lease_id, 5.0, 1.5)


def test_renew_release_and_same_holder_takes_back():
    t = LeaseTable()
    a = t.request(req(), 0.0, 0.0)
    r = t.request(req(op="renew", lease_id=a.lease_id), 1.5, 1.5)
    assert r.granted and r.expires_s == 3.5
    bad = t.request(req(op="renew", lease_id="stale"), 1.6, 1.6)
    assert not bad.granted and "not the current one" in bad.reason
    again = t.request(req(), 1.7, 1.7)  # a restarted perception takes its own lease back
    assert again.granted and again.lease_id != a.lease_id
    assert t.check("zenither", a.lease_id, 1.8, 1.8) is not None, "the old id is dead"
    rel = t.request(req(op="release", lease_id=again.lease_id), 2.0, 2.0)
    assert rel.granted and t.holder("zenither", 2.0, 2.0) == ""


def test_a_gone_holder_loses_every_lease():
    t = LeaseTable()
    t.request(req("zenither"), 0.0, 0.0)
    t.request(req("tilt"), 0.0, 0.0)
    t.request(req("arm", holder="manipulation"), 0.0, 0.0)
    assert sorted(t.revoke_holder("perception")) == ["tilt", "zenither"]
    assert t.holder("arm", 0.1, 0.1) == "manipulation"


def test_unknown_actuator_is_refused():
    t = LeaseTable(actuators=("base",))
    assert "no actuator" in t.request(req("arm"), 0.0, 0.0).reason


def test_a_nameless_holder_is_refused():
    assert "holder name" in LeaseTable().request(req(holder=""), 0.0, 0.0).reason


def test_the_renewals_of_several_actuators_go_out_together():
    """A holder's renewals are in flight at once, not one round trip after another (sequential
    round trips on a loaded machine added up past the TTL and the first actuator lapsed)."""
    import asyncio

    from schemas.hw import LeaseReply
    from services.common.lease import Lease

    class Clock:
        async def sleep(self, s):
            await asyncio.sleep(0)

    class Bus:
        def __init__(self):
            self.in_flight = self.max_in_flight = 0
            self.renewals = 0
            self.gate = asyncio.Event()

        async def ask(self, spec, req, timeout=None):
            if req.op == "renew":
                self.in_flight += 1
                self.max_in_flight = max(self.max_in_flight, self.in_flight)
                self.renewals += 1
                if self.renewals >= 3:
                    self.gate.set()
                await self.gate.wait()   # every renewal waits until three are out: sequential ones never get there
                self.in_flight -= 1
            return LeaseReply(actuator=req.actuator, granted=True, lease_id=req.lease_id or f"id-{req.actuator}")

    async def main():
        bus = Bus()
        lease = await Lease(bus, Clock(), "manipulation", ["zenither", "arm", "gripper"], driver="").acquire()
        try:
            await asyncio.wait_for(bus.gate.wait(), 2.0)
        finally:
            lease._task.cancel()
        assert bus.max_in_flight == 3 and lease.held

    asyncio.run(main())


def test_a_lapsed_lease_is_taken_back_only_if_asked_and_still_free():
    """Under load a holder not scheduled for its TTL finds its lease lapsed (the driver has held
    the actuator: the base stopped). With ``retake_lapsed`` (navigation's base) the renewal's
    refusal is followed by an acquire: the same holder goes on under a new id. Never when
    someone else holds it now, and never without the flag (then the lease is lost, as before)."""
    import asyncio

    from services.common.lease import Lease

    class Clock:
        async def sleep(self, s):
            await asyncio.sleep(0)

    def driver_bus(table: LeaseTable, lapse_to: str | None):
        class Bus:
            renewals = 0

            async def ask(self, spec, req, timeout=None):
                if req.op == "renew":
                    Bus.renewals += 1
                    if Bus.renewals == 2:  # the holder was not scheduled: its lease lapsed meanwhile
                        table.held.clear()
                        if lapse_to is not None:  # and another took the actuator
                            table.request(LeaseRequest(actuator=req.actuator, holder=lapse_to), 0.0, 0.0)
                return table.request(req, 0.0, 0.0)
        return Bus()

    async def main(retake: bool, lapse_to: str | None) -> tuple[Lease, LeaseTable, str]:
        table = LeaseTable()
        bus = driver_bus(table, lapse_to)
        lease = await Lease(bus, Clock(), "navigation", ["base"], driver="", retake_lapsed=retake).acquire()
        first = lease.id("base")
        for _ in range(20):
            await asyncio.sleep(0)
        lease._task.cancel()
        return lease, table, first

    lease, table, first = asyncio.run(main(True, None))
    assert lease.held and lease.retaken == 1 and lease.id("base") != first
    assert table.holder("base", 0.0, 0.0) == "navigation" and table.held["base"].lease_id == lease.id("base")
    lease, table, _ = asyncio.run(main(True, "executive"))
    assert not lease.held and "executive" in lease.lost_reason and table.holder("base", 0.0, 0.0) == "executive"
    lease, _, _ = asyncio.run(main(False, None))
    assert not lease.held and lease.retaken == 0 and "not the current one" in lease.lost_reason
