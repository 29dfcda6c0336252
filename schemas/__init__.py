"""Every wire message of EL-E on Zenoh, the msgpack codec, and the key expressions.

    from schemas import Keys, encode, decode
    from schemas.click import Click
"""

from schemas.codec import DecodeError, Message, NDArray, decode, encode, json_schemas, registry, to_jsonable
from schemas.keys import DEFAULT_NAMESPACE, Keys

# import every message module so the registry is complete
from schemas import action, click, common, hw, interface, perception, sim, supervisor  # noqa: E402,F401

__all__ = [
    "DecodeError", "Message", "NDArray", "decode", "encode", "json_schemas", "registry", "to_jsonable",
    "DEFAULT_NAMESPACE", "Keys", "action", "click", "common", "hw", "interface", "perception", "sim", "supervisor",
]
