"""PROTOCOL_VERSION (message 300), which pymavlink 2.4's generated dialects lack.

MAVLink's ``common.xml`` has PROTOCOL_VERSION (id 300, CRC extra 217): the reply
to MAV_CMD_REQUEST_PROTOCOL_VERSION and to REQUEST_MESSAGE(300). The generated
``pymavlink.dialects.v20.common`` of this pymavlink version does not contain
it, so this module defines it the way the generator writes every message (a
``MAVLink_message`` subclass with its wire format) and registers it in the
dialect's ``mavlink_map``, so ``parse_buffer`` decodes it like any other.
"""

# ruff: noqa: RUF012  (class attributes laid out exactly as pymavlink's generated messages)
from __future__ import annotations

import os
import struct
from collections.abc import Sequence

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

MAVLINK_MSG_ID_PROTOCOL_VERSION = 300


class MAVLink_protocol_version_message(mavlink.MAVLink_message):  # type: ignore[misc]  # noqa: N801
    """Version and capability of the protocol: version, min, max (x100), two 8-byte hashes."""

    id = MAVLINK_MSG_ID_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    ordered_fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict[str, str] = {}
    fieldenums_by_name: dict[str, str] = {}
    fieldunits_by_name: dict[str, str] = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(
        self,
        version: int,
        min_version: int,
        max_version: int,
        spec_version_hash: Sequence[int],
        library_version_hash: Sequence[int],
    ) -> None:
        mavlink.MAVLink_message.__init__(self, MAVLINK_MSG_ID_PROTOCOL_VERSION, "PROTOCOL_VERSION")
        self._fieldnames = MAVLink_protocol_version_message.fieldnames
        self._instance_field = None
        self._instance_offset = -1
        self.version = version
        self.min_version = min_version
        self.max_version = max_version
        self.spec_version_hash = spec_version_hash
        self.library_version_hash = library_version_hash

    def pack(self, mav: mavlink.MAVLink, force_mavlink1: bool = False) -> bytes:
        """Serialize (MAVLink 2 only: the message id does not fit MAVLink 1)."""
        payload = self.unpacker.pack(
            self.version, self.min_version, self.max_version, *self.spec_version_hash, *self.library_version_hash
        )
        return bytes(self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1))


mavlink.mavlink_map.setdefault(MAVLINK_MSG_ID_PROTOCOL_VERSION, MAVLink_protocol_version_message)
