"""The wire codec: pydantic v2 models <-> msgpack bytes, numpy arrays as {dtype, shape, data}.

Every message is a `Message` subclass. On the wire it is the msgpack of `model_dump()`, with
numpy arrays as a map ``{"dtype": "<f4", "shape": [n, 3], "data": <bytes>}`` (never lists), and
the Zenoh encoding ``application/msgpack;<schema-name>/<version>`` names the model.

    >>> from schemas.click import Click
    >>> raw = encode(Click(point_m=(1.0, 0.0, 0.7)))
    >>> decode(Click, raw).point_m
    (1.0, 0.0, 0.7)

Decoding never trusts the payload: sizes, dtypes and shapes are checked against the field's
declaration, and every failure raises `DecodeError`, which names the key, the schema and what
was wrong.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Iterable

import msgpack
import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError
from pydantic_core import core_schema

ENCODING_PREFIX = "application/msgpack"
MAX_PAYLOAD_BYTES = 64 * 1024 * 1024
"""Upper bound on one message; anything larger is refused before it is unpacked."""

_REGISTRY: dict[str, type["Message"]] = {}


class DecodeError(ValueError):
    """A payload that could not be turned into the expected message.

    Attributes: ``key`` (the Zenoh key it came on, if known), ``schema`` (the schema expected),
    ``reason`` (what was wrong, readable by a person).
    """

    def __init__(self, reason: str, *, key: str | None = None, schema: str | None = None):
        self.key = key
        self.schema = schema
        self.reason = reason
        super().__init__(f"cannot decode {schema or '?'} on key {key or '?'}: {reason}")


class NDArray:
    """Field annotation for a numpy array with a declared dtype and shape.

    ``Annotated[np.ndarray, NDArray("float32", (None, 3))]``: ``None`` in the shape is any
    length. Python-side, lists and arrays of another numeric dtype are converted (copy); on the
    wire, the dtype must be exactly the declared one and the byte count must match the shape.
    """

    def __init__(self, dtype: str, shape: tuple[int | None, ...], *, finite: bool = False,
                 max_abs: float | None = None, check: Any = None):
        self.dtype = np.dtype(dtype)
        self.shape = tuple(shape)
        self.finite = finite  # no NaN or inf (poses, joint targets); off where NaN means "no return"
        self.max_abs = max_abs  # |value| bound (metres, radians): 1e300 is not a pose
        self.check = check  # extra validation of the array (raises ValueError)

    def describe(self) -> str:
        dims = ", ".join("N" if d is None else str(d) for d in self.shape)
        return f"{self.dtype.name}[{dims}]"

    def _check_shape(self, shape: tuple[int, ...]) -> None:
        if len(shape) != len(self.shape) or any(
            want is not None and want != got for want, got in zip(self.shape, shape)
        ):
            raise ValueError(f"shape {list(shape)} does not match {self.describe()}")

    def _from_wire(self, value: dict) -> np.ndarray:
        try:
            dtype = np.dtype(value["dtype"])
            shape = tuple(int(s) for s in value["shape"])
            data = value["data"]
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"array must be {{dtype, shape, data}}: {exc}") from None
        if dtype != self.dtype:
            raise ValueError(f"dtype {dtype.name} where {self.describe()} is declared")
        if any(s < 0 for s in shape):
            raise ValueError(f"negative dimension in shape {list(shape)}")
        self._check_shape(shape)
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise ValueError("array data must be bytes")
        expected = math.prod(shape) * dtype.itemsize
        if len(data) != expected:
            raise ValueError(f"array data has {len(data)} bytes, shape {list(shape)} needs {expected}")
        return self._check_values(np.frombuffer(data, dtype=dtype).reshape(shape))

    def _check_values(self, arr: np.ndarray) -> np.ndarray:
        if self.finite and arr.size and not np.all(np.isfinite(arr)):
            raise ValueError(f"{self.describe()} must be finite (NaN or inf found)")
        if self.max_abs is not None and arr.size and float(np.nanmax(np.abs(arr))) > self.max_abs:
            raise ValueError(f"{self.describe()} has a value beyond +-{self.max_abs:g}")
        if self.check is not None:
            self.check(arr)
        return arr

    def validate(self, value: Any) -> np.ndarray:
        if isinstance(value, dict):
            return self._from_wire(value)
        if isinstance(value, np.ndarray):
            arr = value
            if arr.dtype != self.dtype:
                if not np.can_cast(arr.dtype, self.dtype, casting="same_kind"):
                    raise ValueError(f"dtype {arr.dtype.name} cannot become {self.describe()}")
                arr = arr.astype(self.dtype)
        else:
            arr = np.asarray(value, dtype=self.dtype)
        self._check_shape(arr.shape)
        return self._check_values(arr)

    def serialize(self, arr: np.ndarray, info: Any = None) -> dict:
        """``{dtype, shape, data}``. For msgpack (python mode) ``data`` is a zero-copy view of the
        array's memory, which msgpack packs as bin; for JSON it is bytes (base64 by the model)."""
        arr = np.ascontiguousarray(arr)
        json_mode = info is not None and getattr(info, "mode", "python") == "json"
        data = arr.tobytes() if json_mode else memoryview(arr.reshape(-1).view(np.uint8))
        return {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": data}

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> core_schema.CoreSchema:
        return core_schema.no_info_plain_validator_function(
            self.validate,
            serialization=core_schema.plain_serializer_function_ser_schema(self.serialize, info_arg=True),
        )

    def __get_pydantic_json_schema__(self, schema: Any, handler: Any) -> dict:
        return {
            "type": "object",
            "description": f"numpy array {self.describe()} as {{dtype, shape, data: bytes}}",
            "properties": {
                "dtype": {"type": "string", "const": self.dtype.str},
                "shape": {"type": "array", "items": {"type": "integer"}},
                "data": {"type": "string", "format": "binary"},
            },
            "required": ["dtype", "shape", "data"],
        }


class Message(BaseModel):
    """Base of every wire message. Subclasses are registered under their schema name.

    ``SCHEMA_VERSION`` is bumped whenever a field changes meaning or is removed.
    """

    model_config = ConfigDict(extra="forbid", arbitrary_types_allowed=True, ser_json_bytes="base64")
    SCHEMA_VERSION: ClassVar[int] = 1

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        if not cls.__pydantic_generic_metadata__["parameters"]:  # skip unparametrised generics
            _REGISTRY[cls.schema_name()] = cls

    @classmethod
    def schema_name(cls) -> str:
        return cls.__name__

    @classmethod
    def schema_id(cls) -> str:
        """``<schema-name>/<version>``, the part after ``;`` in the Zenoh encoding."""
        return f"{cls.schema_name()}/{cls.SCHEMA_VERSION}"

    @classmethod
    def zenoh_encoding(cls) -> str:
        """The Zenoh encoding string, ``application/msgpack;<schema-name>/<version>``."""
        return f"{ENCODING_PREFIX};{cls.schema_id()}"


def registry() -> dict[str, type[Message]]:
    """Every concrete message model by schema name (import `schemas` first to fill it)."""
    return dict(_REGISTRY)


def encode(msg: Message) -> bytes:
    """Message -> msgpack bytes."""
    return msgpack.packb(msg.model_dump(mode="python"), use_bin_type=True)


def _unpack(payload: bytes | bytearray | memoryview) -> Any:
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    return msgpack.unpackb(payload, raw=False, strict_map_key=True)


def decode(
    model: type[Message],
    payload: bytes | bytearray | memoryview,
    *,
    key: str | None = None,
    encoding: str | None = None,
) -> Message:
    """msgpack bytes -> ``model``; raises `DecodeError` for any problem.

    When ``encoding`` (the Zenoh encoding string) is given and names another schema, that is an
    error too: a message of another type on this key.
    """
    schema = model.schema_id()
    if encoding is not None and encoding not in ("", "zenoh/bytes"):
        prefix, _, got = encoding.partition(";")
        if prefix != ENCODING_PREFIX:
            raise DecodeError(f"encoding {encoding!r} is not {ENCODING_PREFIX}", key=key, schema=schema)
        if got and got != schema:
            raise DecodeError(f"wrong schema {got!r}", key=key, schema=schema)
    try:
        obj = _unpack(payload)
    except Exception as exc:  # msgpack raises a zoo of types
        raise DecodeError(f"not msgpack: {exc}", key=key, schema=schema) from None
    if not isinstance(obj, dict):
        raise DecodeError(f"expected a map, got {type(obj).__name__}", key=key, schema=schema)
    try:
        return model.model_validate(obj)
    except ValidationError as exc:
        errors = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or '<root>'}: {e['msg']}" for e in exc.errors()[:5]
        )
        raise DecodeError(errors, key=key, schema=schema) from None


def to_jsonable(msg: Message, *, max_array: int = 8) -> Any:
    """A printable view of a message for people (`elle echo`): arrays are summarised."""

    def walk(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            flat = value.ravel()
            head = flat[:max_array].tolist()
            summary: dict[str, Any] = {"dtype": value.dtype.name, "shape": list(value.shape), "head": head}
            if value.size and np.issubdtype(value.dtype, np.number):
                finite = flat[np.isfinite(flat)] if np.issubdtype(value.dtype, np.floating) else flat
                if finite.size:
                    summary["min"] = float(finite.min())
                    summary["max"] = float(finite.max())
            return summary
        if isinstance(value, BaseModel):
            return {name: walk(getattr(value, name)) for name in type(value).model_fields}
        if isinstance(value, (list, tuple)):
            return [walk(v) for v in value]
        if isinstance(value, dict):
            return {k: walk(v) for k, v in value.items()}
        if isinstance(value, bytes):
            return f"<{len(value)} bytes>"
        if isinstance(value, float) and not math.isfinite(value):
            return str(value)
        return value

    return walk(msg)


def json_schemas(models: Iterable[type[Message]] | None = None) -> dict[str, dict]:
    """JSON Schema of each model, keyed by ``<schema-name>/<version>`` (`elle schemas`)."""
    out = {}
    for model in models if models is not None else registry().values():
        schema = model.model_json_schema(mode="validation")
        schema["x-zenoh-encoding"] = model.zenoh_encoding()
        out[model.schema_id()] = schema
    return out
