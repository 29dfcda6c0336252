"""The codec: every registered schema round-trips (property-based), and bad payloads raise one
typed error that names the key, the schema and the problem."""

from __future__ import annotations

from typing import Annotated

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

import schemas
from schemas import DecodeError, decode, encode, registry
from schemas.action import Feedback, GoalRequest, Result
from schemas.click import Click
from schemas.codec import Message, NDArray
from schemas.hw import ArmCmd, Image, LaserScan
from schemas.perception import PointCloud
from tests.strategies import strategy_for

ALL_MODELS = sorted(registry().items())


def assert_same(a, b) -> None:
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    elif isinstance(a, BaseModel):
        assert type(a) is type(b)
        for name in type(a).model_fields:
            assert_same(getattr(a, name), getattr(b, name))
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert_same(x, y)
    else:
        assert a == b


def test_registry_is_complete():
    names = set(registry())
    for required in ("BaseCmdVel", "Odometry", "ZenitherCmd", "ZenitherState", "TiltCmd", "TiltState", "LaserScan",
                     "ArmCmd", "ArmState", "GripperCmd", "GripperState", "FingerWrenches", "ForcePlateWrench", "PalmIR",
                     "Image", "PanTiltCmd", "PanTiltState", "EStop", "Clock", "ResetRequest", "LaserPointerCmd", "Truth",
                     "Click", "PixelClick", "ClickStatus", "ClickRequest", "Heartbeat", "GoalResponse", "CancelRequest",
                     "ActionStatus"):
        assert required in names, required


@pytest.mark.parametrize("name,model", ALL_MODELS, ids=[n for n, _ in ALL_MODELS])
def test_round_trip_every_schema(name, model):
    @settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(strategy_for(model))
    def check(msg):
        raw = encode(msg)
        back = decode(model, raw, key="k", encoding=model.zenoh_encoding())
        assert_same(msg, back)

    check()


@settings(max_examples=20, deadline=None)
@given(st.sampled_from([GoalRequest[Click], Feedback[Click], Result[Click]]), st.data())
def test_round_trip_action_envelopes(model, data):
    msg = data.draw(strategy_for(model))
    assert_same(msg, decode(model, encode(msg)))


def test_arrays_travel_as_bytes_not_lists():
    cloud = PointCloud(points_m=np.arange(12, dtype=np.float32).reshape(4, 3))
    wire = msgpack.unpackb(encode(cloud))
    arr = wire["points_m"]
    assert set(arr) == {"dtype", "shape", "data"}
    assert arr["shape"] == [4, 3] and isinstance(arr["data"], bytes) and len(arr["data"]) == 48


def test_encoding_names_schema_and_version():
    assert Click.zenoh_encoding() == "application/msgpack;Click/1"


def _error(fn) -> DecodeError:
    with pytest.raises(DecodeError) as info:
        fn()
    return info.value


def test_wrong_dtype_is_an_error_naming_key_and_schema():
    wire = msgpack.unpackb(encode(PointCloud(points_m=np.zeros((2, 3), np.float32))))
    wire["points_m"]["dtype"] = "<f8"
    wire["points_m"]["data"] = b"\0" * 48
    err = _error(lambda: decode(PointCloud, msgpack.packb(wire), key="elle/x/cloud"))
    assert err.key == "elle/x/cloud" and err.schema == "PointCloud/1" and "dtype" in err.reason


def test_wrong_shape_and_lying_size_are_errors():
    wire = msgpack.unpackb(encode(ArmCmd(positions_rad=np.zeros(5))))
    wire["positions_rad"]["shape"] = [4]
    wire["positions_rad"]["data"] = b"\0" * 32
    assert "shape" in _error(lambda: decode(ArmCmd, msgpack.packb(wire))).reason
    wire = msgpack.unpackb(encode(PointCloud(points_m=np.zeros((2, 3), np.float32))))
    wire["points_m"]["shape"] = [10**9, 3]
    assert "bytes" in _error(lambda: decode(PointCloud, msgpack.packb(wire))).reason


def test_garbage_and_wrong_schema_are_errors():
    assert "msgpack" in _error(lambda: decode(Click, b"\xc1\xc1")).reason
    assert "map" in _error(lambda: decode(Click, msgpack.packb([1, 2]))).reason
    assert "wrong schema" in _error(lambda: decode(Click, encode(Click(point_m=(0, 0, 0))), encoding="application/msgpack;Odometry/1")).reason
    assert "extra" in _error(lambda: decode(Click, msgpack.packb({"point_m": [0, 0, 0], "bogus": 1}))).reason.lower()


def test_image_data_must_match_its_size():
    ok = Image(camera="omni", width=2, height=2, data=bytes(12), intrinsics=dict(fx=1, fy=1, cx=1, cy=1), T_camera_in_base=np.eye(4))
    wire = msgpack.unpackb(encode(ok))
    wire["data"] = bytes(11)
    assert "needs 12 bytes" in _error(lambda: decode(Image, msgpack.packb(wire))).reason
    np.testing.assert_array_equal(decode(Image, encode(ok)).to_array(), np.zeros((2, 2, 3), np.uint8))


def test_nan_rejected_where_finite_is_declared():
    wire = msgpack.unpackb(encode(LaserScan(angle_min_rad=-1, angle_increment_rad=0.1, ranges_m=np.zeros(3, np.float32))))
    wire["tilt_rad"] = float("nan")
    assert "tilt_rad" in _error(lambda: decode(LaserScan, msgpack.packb(wire))).reason
    wire = msgpack.unpackb(encode(ArmCmd(positions_rad=np.zeros(5))))
    wire["positions_rad"]["data"] = np.array([0, float("nan"), 0, 0, 0]).tobytes()
    assert "finite" in _error(lambda: decode(ArmCmd, msgpack.packb(wire))).reason


@pytest.mark.parametrize("bad", ["nan", "zeros", "huge", "shear", "reflection", "far"])
def test_transforms_are_rigid_where_decoded(bad):
    """issue 14: an Image whose T_camera_in_base was NaN / zeros / 1e300 passed decoding and
    raised LinAlgError in the interface; a transform is now a finite rigid one or refused."""
    from schemas.hw import CameraIntrinsics, Image

    T = np.eye(4)
    if bad == "nan":
        T[:] = np.nan
    elif bad == "zeros":
        T[:] = 0.0
    elif bad == "huge":
        T[:] = 1e300
    elif bad == "shear":
        T[0, 1] = 0.5
    elif bad == "reflection":
        T[0, 0] = -1.0
    else:
        T[0, 3] = 1e6
    good = Image(camera="omni", width=2, height=2, data=bytes(12), intrinsics=CameraIntrinsics(fx=1, fy=1, cx=1, cy=1),
                 T_camera_in_base=np.eye(4))
    wire = msgpack.unpackb(encode(good))
    wire["T_camera_in_base"]["data"] = T.tobytes()
    assert "T_camera_in_base" in _error(lambda: decode(Image, msgpack.packb(wire))).reason
    assert decode(Image, encode(good)).T_camera_in_base.shape == (4, 4)


def test_compressed_images_and_laser_lines_validated():
    from schemas.hw import CameraIntrinsics, Image

    k = CameraIntrinsics(fx=1, fy=1, cx=1, cy=1)
    wire = msgpack.unpackb(encode(Image(camera="omni", width=2, height=2, data=bytes(12), intrinsics=k, T_camera_in_base=np.eye(4))))
    wire.update(encoding="jpeg", data=b"x")  # the payload: it killed the interface's laser task
    assert "signature" in _error(lambda: decode(Image, msgpack.packb(wire))).reason
    # a signature with garbage after it passes decoding; to_array refuses it with ValueError (the handler's to count)
    img = decode(Image, msgpack.packb(dict(wire, data=b"\xff\xd8\xffgarbage")))
    with pytest.raises(ValueError):
        img.to_array()
    line = msgpack.unpackb(encode(LaserScan(angle_min_rad=-1, angle_increment_rad=0.1, ranges_m=np.zeros(3, np.float32))))
    for field, value, why in (("ranges_m", {"dtype": "<f4", "shape": [3], "data": np.array([1, -2, 3], np.float32).tobytes()}, "negative"),
                              ("ranges_m", {"dtype": "<f4", "shape": [20000], "data": bytes(80000)}, "beams"),
                              ("angle_increment_rad", 1e300, "angle_increment_rad"),
                              ("range_min_m", 50.0, "range_min_m")):
        assert why in _error(lambda: decode(LaserScan, msgpack.packb(dict(line, **{field: value})))).reason


def test_ids_and_reasons_cannot_forge_log_lines():
    from schemas.click import Click, ClickRequest

    for model, field, base in ((Click, "id", {"point_m": (1.0, 0.0, 0.5)}), (ClickRequest, "reason", {"reason": "ok"})):
        wire = msgpack.unpackb(encode(model(**base)))
        wire[field] = "x\n12:00:00.000 INFO    elle.interface: forged"
        assert "control characters" in _error(lambda: decode(model, msgpack.packb(wire))).reason
    wire = msgpack.unpackb(encode(Click(point_m=(1.0, 0.0, 0.5))))
    wire["point_m"] = [float("nan"), 0.0, 0.0]
    assert "finite" in _error(lambda: decode(Click, msgpack.packb(wire))).reason


def test_python_side_conversion_of_arrays():
    cmd = ArmCmd(positions_rad=[0, 1, 2, 3, 4])
    assert cmd.positions_rad.dtype == np.float64
    with pytest.raises(ValueError):
        ArmCmd(positions_rad=[0, 1, 2])


def test_json_schemas_for_every_model():
    out = schemas.json_schemas()
    assert set(out) == {m.schema_id() for m in registry().values()}
    cloud = out["PointCloud/1"]
    assert cloud["x-zenoh-encoding"] == "application/msgpack;PointCloud/1"
    assert "points_m" in cloud["properties"]


def test_goal_ids_are_short_key_segments():
    """`elle bench fuzz` found it: a 100 kB goal id from the wire became the key of the goal's
    feedback, which no Zenoh batch can hold; put with congestion control BLOCK, zenoh-python
    panicked and the service died. Goal ids are now short key-safe segments."""
    from schemas.action import CancelRequest, GoalRequest
    from schemas.perception import ScanGoal

    ok = GoalRequest[ScanGoal](goal_id="a1b2c3", goal=ScanGoal())
    wire = msgpack.unpackb(encode(ok))
    for bad in ("x" * 100_000, "a/b", "a*", "", "id\n"):
        assert "goal_id" in _error(lambda: decode(GoalRequest[ScanGoal], msgpack.packb(dict(wire, goal_id=bad)))).reason
        assert "goal_id" in _error(lambda: decode(CancelRequest, msgpack.packb({"goal_id": bad}))).reason
    assert "timeout_s" in _error(lambda: decode(GoalRequest[ScanGoal], msgpack.packb(dict(wire, timeout_s=float("inf"))))).reason
