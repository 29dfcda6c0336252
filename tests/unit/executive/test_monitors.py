from services.executive.monitors import ServiceSeen, check_estop, check_gripper, check_services

NEEDED = ["sim", "navigation"]


def test_a_missing_or_dead_service_is_a_fault():
    faults = check_services({"sim": ServiceSeen(alive=True, heartbeat_wall_s=10.0)}, NEEDED, 10.5, 2.0)
    assert [(f.kind, f.subject) for f in faults] == [("service_gone", "navigation")]
    faults = check_services({"sim": ServiceSeen(alive=True, heartbeat_wall_s=10.0),
                             "navigation": ServiceSeen(alive=False, heartbeat_wall_s=10.0)}, NEEDED, 10.5, 2.0)
    assert [f.subject for f in faults] == ["navigation"]


def test_a_stale_heartbeat_with_a_live_token_is_a_hung_service():
    seen = {"sim": ServiceSeen(alive=True, heartbeat_wall_s=10.0), "navigation": ServiceSeen(alive=True, heartbeat_wall_s=7.0)}
    faults = check_services(seen, NEEDED, 10.0, 2.0)
    assert [(f.kind, f.subject) for f in faults] == [("service_hung", "navigation")]
    assert "no heartbeat for 3.0 s" in faults[0].reason


def test_all_healthy_and_a_just_started_service_are_not_faults():
    seen = {"sim": ServiceSeen(alive=True, heartbeat_wall_s=9.9), "navigation": ServiceSeen(alive=True)}
    assert check_services(seen, NEEDED, 10.0, 2.0) == []


def test_estop_engaged_or_unknown_fails_closed():
    assert check_estop(False) == []
    assert check_estop(True, "button")[0].reason == "the emergency stop is engaged (button)"
    assert "unknown" in check_estop(None)[0].reason


def test_gripper_staleness():
    assert check_gripper(0.2, 1.0) == []
    assert check_gripper(None, 1.0) and check_gripper(3.0, 1.0)
