"""Where the alignment padding is in a plain-CDR (XCDR1) encoding of an rclpy message.

Fast CDR does not clear the padding bytes it skips, so rclpy's `serialize_message`
leaves whatever was in memory there. To compare encodings byte by byte, the padding
positions are computed here from the message's rosidl introspection (`SLOT_TYPES`),
independently of the Rust encoder.
"""

import importlib

from rosidl_parser import definition as idl

_SIZES = {
    "boolean": 1,
    "octet": 1,
    "char": 1,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "int64": 8,
    "uint64": 8,
    "float": 4,
    "double": 8,
}


class Layout:
    """Walks a message, tracking the payload offset and the padding bytes passed."""

    def __init__(self):
        self.pos = 0
        self.padding: list[int] = []

    def _align(self, n: int):
        pad = (-self.pos) % n
        self.padding.extend(range(self.pos, self.pos + pad))
        self.pos += pad

    def _primitive(self, size: int):
        self._align(min(size, 8))
        self.pos += size

    def _value(self, t, value):
        if isinstance(t, idl.BasicType):
            self._primitive(_SIZES[t.typename])
        elif isinstance(t, idl.AbstractWString):
            raise NotImplementedError("wstring")
        elif isinstance(t, idl.AbstractString):
            self._primitive(4)
            self.pos += len(value.encode("utf-8")) + 1
        elif isinstance(t, idl.NamespacedType):
            self.message(value)
        elif isinstance(t, idl.Array):
            for item in value:
                self._value(t.value_type, item)
        elif isinstance(t, idl.AbstractSequence):
            self._primitive(4)
            for item in value:
                self._value(t.value_type, item)
        else:
            raise NotImplementedError(type(t).__name__)

    def message(self, msg):
        for name, t in zip(msg.get_fields_and_field_types(), type(msg).SLOT_TYPES):
            self._value(t, getattr(msg, name))
        return self


def message_class(t: idl.NamespacedType):
    """The Python class of a nested message type."""
    module = importlib.import_module(".".join(t.namespaces))
    return getattr(module, t.name)


def compare(rust: bytes, py: bytes, msg) -> list[str]:
    """Differences between two CDR encodings of `msg` (with the 4-byte encapsulation
    header), ignoring the content of padding bytes in `py`; empty if they agree."""
    layout = Layout().message(msg)
    end = 4 + layout.pos
    problems = []
    if rust[:4] != b"\x00\x01\x00\x00" or py[:4] != b"\x00\x01\x00\x00":
        problems.append(f"headers {rust[:4].hex()} / {py[:4].hex()}, want 00010000")
    if len(rust) != end:
        problems.append(f"rust length {len(rust)}, layout says {end}")
    if not end <= len(py) < end + 4:
        problems.append(f"rclpy length {len(py)}, layout says {end} (+ up to 3 padding)")
    padding = {4 + p for p in layout.padding}
    for i in range(4, min(end, len(rust), len(py))):
        if i in padding:
            if rust[i] != 0:
                problems.append(f"rust padding byte {i} is {rust[i]:#04x}")
        elif rust[i] != py[i]:
            problems.append(f"byte {i}: rust {rust[i]:#04x}, rclpy {py[i]:#04x}")
    return problems
