"""Hypothesis strategies for every message model, derived from the models' own annotations.

`strategy_for(Model)` walks the fields: floats within the field's ge/le bounds, text within its
length bounds and pattern, Literals,
tuples, lists, optionals, nested structs, and `NDArray` fields as arrays of the declared dtype
and shape. Models with cross-field rules get a small fix-up (`_FIXUPS`).
"""

from __future__ import annotations

import types
import typing
from typing import Any, Literal, Union

import numpy as np
from annotated_types import Ge, Gt, Le, Lt, MaxLen, MinLen
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from pydantic import BaseModel

from schemas.codec import NDArray


def _float_strategy(metadata: list[Any]) -> st.SearchStrategy:
    lo, hi = -1e6, 1e6
    exclude_lo = exclude_hi = False
    for m in metadata:
        if isinstance(m, Ge):
            lo = float(m.ge)
        elif isinstance(m, Gt):
            lo, exclude_lo = float(m.gt), True
        elif isinstance(m, Le):
            hi = float(m.le)
        elif isinstance(m, Lt):
            hi, exclude_hi = float(m.lt), True
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, exclude_min=exclude_lo, exclude_max=exclude_hi)


def _int_strategy(metadata: list[Any]) -> st.SearchStrategy:
    lo, hi = -(2**31), 2**31
    for m in metadata:
        if isinstance(m, Ge):
            lo = int(m.ge)
        elif isinstance(m, Gt):
            lo = int(m.gt) + 1
        elif isinstance(m, Le):
            hi = int(m.le)
        elif isinstance(m, Lt):
            hi = int(m.lt) - 1
    return st.integers(lo, hi)


def _str_strategy(metadata: list[Any]) -> st.SearchStrategy:
    """Text within the field's min/max length and, when it has one, matching its pattern."""
    lo, hi, pattern = 0, 20, None
    for m in metadata:
        if isinstance(m, MinLen):
            lo = int(m.min_length)
        elif isinstance(m, MaxLen):
            hi = min(hi, int(m.max_length)) if m.max_length >= lo else int(m.max_length)
        elif getattr(m, "pattern", None):
            pattern = m.pattern
    hi = max(hi, lo)
    if pattern is None:  # printable: ids and reasons refuse control characters (schemas.common.Printable)
        return st.text(st.characters(blacklist_categories=("Cc", "Cs")), min_size=lo, max_size=hi)
    return st.from_regex(pattern, fullmatch=True).filter(lambda t: lo <= len(t) <= hi)


def _rigid_strategy() -> st.SearchStrategy:
    """Rigid 4x4 transforms (what `schemas.common.Transform4` accepts)."""
    from scipy.spatial.transform import Rotation

    def build(q_t):
        q, t = q_t
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(q).as_matrix() if np.linalg.norm(q) > 1e-3 else np.eye(3)
        T[:3, 3] = t
        return T

    unit = st.floats(-1.0, 1.0, allow_nan=False)
    return st.tuples(st.tuples(unit, unit, unit, unit), st.tuples(*[st.floats(-100.0, 100.0, allow_nan=False)] * 3)).map(build)


def _array_strategy(spec: NDArray) -> st.SearchStrategy:
    if spec.check is not None and spec.shape == (4, 4):
        return _rigid_strategy()
    shape = st.tuples(*[st.just(d) if d is not None else st.integers(0, 40) for d in spec.shape])
    if spec.dtype.kind == "f":
        bound = min(1e6, spec.max_abs) if spec.max_abs is not None else 1e6
        lo = 0.0 if spec.check is not None else -bound  # a checked vector here: laser ranges, never negative
        elements = st.floats(lo, bound, allow_nan=False, width=spec.dtype.itemsize * 8)
    else:
        elements = None
    return shape.flatmap(lambda s: hnp.arrays(spec.dtype, s, elements=elements))


def strategy_for_annotation(ann: Any, metadata: list[Any] | None = None) -> st.SearchStrategy:
    metadata = list(metadata or [])
    origin = typing.get_origin(ann)
    if origin is typing.Annotated:
        base, *extra = typing.get_args(ann)
        for e in extra:
            if isinstance(e, NDArray):
                return _array_strategy(e)
        return strategy_for_annotation(base, metadata + [e for e in extra])
    if origin in (Union, types.UnionType):
        return st.one_of(*[strategy_for_annotation(a, metadata) for a in typing.get_args(ann)])
    if origin is Literal:
        return st.sampled_from(typing.get_args(ann))
    if origin is tuple:
        return st.tuples(*[strategy_for_annotation(a) for a in typing.get_args(ann)])
    if origin is list:
        (item,) = typing.get_args(ann)
        lo = max([int(m.min_length) for m in metadata if isinstance(m, MinLen)], default=0)
        hi = min([int(m.max_length) for m in metadata if isinstance(m, MaxLen)] + [max(4, lo)])
        return st.lists(strategy_for_annotation(item), min_size=lo, max_size=max(hi, lo))
    if origin is dict:
        k, v = typing.get_args(ann)
        return st.dictionaries(strategy_for_annotation(k), strategy_for_annotation(v), max_size=3)
    if ann is type(None):
        return st.none()
    if ann is float:
        return _float_strategy(metadata)
    if ann is int:
        return _int_strategy(metadata)
    if ann is bool:
        return st.booleans()
    if ann is str:
        return _str_strategy(metadata)
    if ann is bytes:
        return st.binary(max_size=64)
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return strategy_for(ann)
    raise NotImplementedError(f"no strategy for {ann!r}")


def _field_strategy(field: Any) -> st.SearchStrategy:
    for m in field.metadata:  # pydantic moves Annotated[...] extras of a field into .metadata
        if isinstance(m, NDArray):
            return _array_strategy(m)
    return strategy_for_annotation(field.annotation, field.metadata)


def _fix_image(kw: dict) -> dict:
    channels = {"rgb8": 3, "bgr8": 3, "mono8": 1}.get(kw["encoding"])
    if channels is not None:
        kw["width"], kw["height"] = min(kw["width"], 16), min(kw["height"], 16)
        kw["data"] = bytes(kw["width"] * kw["height"] * channels)
    else:  # compressed: the format's signature first (schemas.hw.IMAGE_SIGNATURES)
        from schemas.hw import IMAGE_SIGNATURES

        kw["data"] = IMAGE_SIGNATURES[kw["encoding"]] + kw["data"]
    return kw


def _fix_laser(kw: dict) -> dict:
    if kw.get("intensities") is not None:
        kw["intensities"] = np.zeros_like(kw["ranges_m"])
    kw["range_min_m"], kw["range_max_m"] = sorted((kw["range_min_m"], kw["range_max_m"]))
    kw["range_min_m"] = min(kw["range_min_m"], 999.0)  # the schema's range_max_m is at most 1000 m
    kw["range_max_m"] = max(kw["range_max_m"], kw["range_min_m"] + 1e-3)
    n = max(1, len(kw["ranges_m"]) - 1)
    kw["angle_min_rad"] = min(kw["angle_min_rad"], 3.1416 - kw["angle_increment_rad"] * n)
    return kw


_FIXUPS = {"Image": _fix_image, "LaserScan": _fix_laser}


def strategy_for(model: type[BaseModel]) -> st.SearchStrategy:
    fields = {name: _field_strategy(f) for name, f in model.model_fields.items()}
    fix = _FIXUPS.get(model.__name__, lambda kw: kw)
    return st.fixed_dictionaries(fields).map(fix).map(lambda kw: model(**kw))
