"""MCAP record opcodes (as in foxglove/mcap's ``python/mcap/mcap/opcode.py``)."""

from __future__ import annotations

from enum import IntEnum

#: The 8 bytes every MCAP file starts (and, when complete, ends) with.
MAGIC = b"\x89MCAP0\r\n"


class Opcode(IntEnum):
    """Record types of MCAP; 0x80 and above are private to an application."""

    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    ATTACHMENT = 0x09
    ATTACHMENT_INDEX = 0x0A
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F


#: Opcodes of the MCAP specification (others below 0x80 are unknown records).
KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
#: The first opcode of the range reserved for private records.
PRIVATE_OPCODE_START = 0x80
