"""MAVLink 2 message signing (mavlink.io/en/guide/message_signing.html) on pymavlink's implementation.

The key is 32 bytes. A key file holds either 64 hexadecimal digits or a passphrase, whose SHA-256
is the key -- the same key MAVProxy's ``signing setup PASSPHRASE`` and QGroundControl's "MAVLink
signing key" setting derive, so one file or one passphrase serves every tool.

When a link has a key, every message it sends is signed, and a message it receives is *signed*
only if its signature checks with the key and its timestamp is newer than the last of its stream
(a replay is unsigned). What may come unsigned is only what reads (:func:`is_read`): heartbeats,
parameter and mission reads, message requests. Everything that changes the vehicle -- arming,
modes, parameters, missions, faults, HIL frames -- needs a valid signature.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import time
from pathlib import Path
from typing import NamedTuple

from .datafile import write_atomic
from .dialect import zagi

__all__ = ["KeyFile", "key_file_arg", "new_key_file_arg", "KEY_BYTES", "LINK_ID_GCS", "LINK_ID_HIL", "LINK_ID_WORLD", "LINK_ID_GCS_CLIENT",
           "LINK_ID_WORLD_CLIENT", "LINK_ID_FAILURE_FORWARD", "SigningError", "load_key", "key_from_text", "save_key", "timestamp_now",
           "is_read", "UNSIGNED_READS", "READ_COMMANDS", "is_disable"]

KEY_BYTES = 32
#: signing link ids: one per link of a component, so each is its own stream (mavlink.io: the
#: timestamp must grow per (link id, system, component)); the autopilot's GCS link is 0
LINK_ID_GCS, LINK_ID_HIL, LINK_ID_WORLD, LINK_ID_GCS_CLIENT, LINK_ID_WORLD_CLIENT = 0, 1, 2, 3, 4
LINK_ID_FAILURE_FORWARD = 5      #: the autopilot's link to its SITL's world port (SYS_FAILURE_EN)
#: signing timestamps count 10 us since 1 January 2015 GMT (mavlink.io, "Timestamp")
_EPOCH_2015 = 1420070400

#: messages a ground station may send unsigned while signing is on: they only read
UNSIGNED_READS = frozenset((
    zagi.MAVLINK_MSG_ID_HEARTBEAT, zagi.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, zagi.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
    zagi.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, zagi.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
    zagi.MAVLINK_MSG_ID_MISSION_REQUEST, zagi.MAVLINK_MSG_ID_MISSION_ACK, zagi.MAVLINK_MSG_ID_RADIO_STATUS,
    zagi.MAVLINK_MSG_ID_SYSTEM_TIME, zagi.MAVLINK_MSG_ID_TIMESYNC,
))
#: commands that only ask for a message
READ_COMMANDS = frozenset((
    zagi.MAV_CMD_REQUEST_MESSAGE, zagi.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, zagi.MAV_CMD_REQUEST_PROTOCOL_VERSION,
    zagi.MAV_CMD_GET_HOME_POSITION,
))
_COMMANDS = (zagi.MAVLINK_MSG_ID_COMMAND_LONG, zagi.MAVLINK_MSG_ID_COMMAND_INT)


class SigningError(ValueError):
    """A key that cannot be used; the message names the file and what is wrong."""


def key_from_text(text: str) -> bytes:
    """The key of a key file's text: 64 hex digits as they are, anything else as a passphrase
    (SHA-256 of its UTF-8, surrounding whitespace stripped)."""
    t = text.strip()
    if not t:
        raise SigningError("empty signing key")
    if re.fullmatch(r"[0-9a-fA-F]{64}", t):
        return bytes.fromhex(t)
    return hashlib.sha256(t.encode("utf-8")).digest()


def load_key(path: str | os.PathLike) -> bytes:
    """The key in ``path`` (see :func:`key_from_text`); :class:`SigningError` naming the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SigningError(f"signing key file {p}: cannot read it ({getattr(exc, 'strerror', None) or exc})")
    try:
        return key_from_text(text)
    except SigningError as exc:
        raise SigningError(f"signing key file {p}: {exc}")


class KeyFile(NamedTuple):
    """A ``--signing-key FILE`` option: the path, and its key (None: the file does not exist yet)."""
    path: Path
    key: bytes | None


def key_file_arg(text: str) -> KeyFile:
    """argparse type of ``--signing-key FILE``: the file must hold a key (one line naming it if not)."""
    try:
        return KeyFile(Path(text), load_key(text))
    except SigningError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def new_key_file_arg(text: str) -> KeyFile:
    """As :func:`key_file_arg`, but a file that does not exist yet is allowed (key None): the
    autopilot saves the key of a SETUP_SIGNING there."""
    if not Path(text).exists():
        return KeyFile(Path(text), None)
    return key_file_arg(text)


def save_key(path: str | os.PathLike, key: bytes) -> None:
    """Write ``key`` as hex to ``path`` atomically, readable by its owner only."""
    write_atomic(Path(path), key.hex() + "\n", mode=0o600)


def timestamp_now() -> int:
    """The signing timestamp of this instant (10 us since 2015)."""
    return int((time.time() - _EPOCH_2015) * 100_000)


def is_read(msg) -> bool:
    """True if ``msg`` may come unsigned while signing is on (it changes nothing)."""
    mid = msg.get_msgId()
    if mid in UNSIGNED_READS:
        return True
    if mid in _COMMANDS:
        return msg.command in READ_COMMANDS
    return False


def is_disable(msg) -> bool:
    """True for the SETUP_SIGNING that turns signing off (all-zero key and timestamp)."""
    return not any(msg.secret_key) and msg.initial_timestamp == 0
