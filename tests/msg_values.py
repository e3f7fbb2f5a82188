"""Deterministic, non-trivial values for any rclpy message type, from its introspection.

Every field gets a value that differs from the default: strings of varying length (so
that the padding after them varies) with non-ASCII text, integers near the ends of their
range, fractional floats, sequences of two or three elements, nested messages filled
recursively.
"""

import itertools

from rosidl_parser import definition as idl

from cdr_layout import message_class

_INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1),
    "uint8": (0, 2**8 - 1),
    "char": (0, 2**8 - 1),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
}

_WORDS = ["a", "cav1", "süd", "left→", "x" * 7, "ümlaut", "rsu_01"]


class Filler:
    def __init__(self, seed: int = 0):
        self._counter = itertools.count(seed)

    def _next(self) -> int:
        return next(self._counter)

    def _scalar(self, t):
        k = self._next()
        if isinstance(t, idl.BasicType):
            name = t.typename
            if name == "boolean":
                return k % 2 == 0
            if name == "octet":
                # Below 128: readers differ on the sign of a lone `byte` (rosbags: int8).
                return bytes([(k * 37 + 1) % 128])
            if name in ("float", "double"):
                # Exactly representable in float32 too.
                return (k + 0.25) * (-1 if k % 2 else 1)
            lo, hi = _INT_RANGES[name]
            # Near the ends, and inside the range however many fields came before.
            near = k % ((hi - lo) // 2)
            return hi - near if k % 2 == 0 else lo + near + 1
        if isinstance(t, idl.AbstractString):
            word = _WORDS[k % len(_WORDS)]
            if isinstance(t, idl.BoundedString):
                word = word[: t.maximum_size]
            return word
        if isinstance(t, idl.NamespacedType):
            return self.fill(message_class(t)())
        raise NotImplementedError(type(t).__name__)

    def _value(self, t):
        if isinstance(t, idl.Array):
            return [self._scalar(t.value_type) for _ in range(t.size)]
        if isinstance(t, idl.AbstractSequence):
            n = 2 + self._next() % 2
            if isinstance(t, idl.BoundedSequence):
                n = min(n, t.maximum_size)
            return [self._scalar(t.value_type) for _ in range(n)]
        return self._scalar(t)

    def fill(self, msg):
        """Sets every field of `msg` and returns it."""
        for name, t in zip(msg.get_fields_and_field_types(), type(msg).SLOT_TYPES):
            setattr(msg, name, self._value(t))
        return msg
