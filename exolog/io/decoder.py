"""Message decoders: how a group of one channel's messages becomes columns of numbers.

Like foxglove/mcap's ``decoder.py``, a reader holds a list of
:class:`DecoderFactory` objects and asks each in turn for a decoder of a
channel's message encoding and schema; the first that answers decodes it. So a
new encoding plugs in as one more factory instead of a subclass of a reader.

exolog's factories: :class:`exolog.io.v1.V1JsonDecoders` (log format v1's flat JSON),
:class:`exolog.io.ros2.CdrDecoders` (ROS 2 CDR) and :class:`exolog.io.ros2.RosJsonDecoders`
(ROS-style JSON: ``header.stamp``, ``name``/``position`` arrays).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, Sequence

import numpy as np

from .reader import Channel, MessageGroup, Schema

__all__ = ["FieldSpec", "MissingField", "DecodedGroup", "MessageDecoder", "DecoderFactory",
           "decoder_for"]

#: A value to read from each message: (field path such as ``position`` or
#: ``pressure.fluid_pressure`` or ``data[2]``, joint name or None).
FieldSpec = tuple[str, "str | None"]


class MissingField(Exception):
    """A field path or joint not in a message: ``what`` it was, ``has`` the alternatives."""

    def __init__(self, what: str, has: list[str]) -> None:
        super().__init__(what)
        self.what, self.has = what, has


@dataclass
class DecodedGroup:
    """The columns of one :class:`~exolog.io.reader.MessageGroup`.

    ``values[spec]`` is float64, one value per message, NaN where a message has no
    value. ``present`` names the specs at least one message carries; ``missing``
    lists ``(message index, what was missing)``; ``non_numeric[spec]`` counts values
    that were not numbers (with what they were); ``empty[spec]`` counts messages
    whose array for it is empty (a JointState may leave ``velocity`` empty);
    ``bad`` counts messages that could not be decoded at all (for example JSON
    nested beyond the limit).
    """

    values: dict[FieldSpec, np.ndarray]
    present: set[FieldSpec] = field(default_factory=set)
    missing: list[tuple[int, MissingField]] = field(default_factory=list)
    non_numeric: dict[FieldSpec, tuple[int, Any]] = field(default_factory=dict)
    empty: dict[FieldSpec, int] = field(default_factory=dict)
    bad: int = 0


class MessageDecoder(Protocol):
    """Decodes groups of one channel's messages into :class:`DecodedGroup` columns."""

    def decode(self, group: MessageGroup) -> DecodedGroup:
        """The columns of ``group``."""


class DecoderFactory(Protocol):
    """Provides decoders for the encodings it knows."""

    def decoder_for(self, channel: Channel, schema: Schema | None,
                    fields: Sequence[FieldSpec]) -> MessageDecoder | None:
        """A decoder reading ``fields`` from ``channel``'s messages, or None if not ours."""


def decoder_for(factories: Sequence[DecoderFactory], channel: Channel, schema: Schema | None,
                fields: Sequence[FieldSpec]) -> MessageDecoder | None:
    """The first decoder any of ``factories`` offers for ``channel`` (None: no factory)."""
    for factory in factories:
        dec = factory.decoder_for(channel, schema, fields)
        if dec is not None:
            return dec
    return None
