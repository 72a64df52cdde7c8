"""MAVLink 2 signing: the key from a passphrase file, our messages signed, the vehicle's checked.

A vehicle with a signing key (ArduPilot's GCS_Signing, once SETUP_SIGNING has installed one)
signs what it sends and, on every channel but its first (USB on a flight controller, SITL's
first TCP port), ignores unsigned or badly signed messages: RADIO_STATUS and RADIO excepted, so
that a telemetry radio's own reports still count. On the open bus of a radio or a Wi-Fi network
this is what keeps anyone who can send a packet from commanding the vehicle.

The key is the SHA-256 of a passphrase, as MAVProxy's ``signing setup PASSPHRASE`` derives it,
so a vehicle set up with MAVProxy (or with ``rangedock signing setup``) and a rangedock given the
same passphrase agree. The passphrase lives in a file (its first line; the line end is not part
of it) that only its owner may read: a file that its group or others can read or write is
refused, as ssh refuses such a private key. The key never appears in a message, a log or a JSON
document: :class:`SigningKey` prints as the file it came from.

:func:`enable` turns signing on for a pymavlink connection (pymavlink's ``setup_signing``: our
messages signed, with the timestamp from the clock; incoming unsigned or badly signed messages
rejected, RADIO_STATUS and RADIO accepted unsigned as ArduPilot accepts them).
:func:`install` sends the key to a vehicle (SETUP_SIGNING) over a link the user trusts and waits
until the vehicle's messages come signed with it.
"""

from __future__ import annotations

import hashlib
import math
import os
import stat
import time
from pathlib import Path
from typing import Any

from ..errors import LinkError, ParameterError

__all__ = ["SigningKey", "passphrase_key", "signing_timestamp", "enable", "install", "UNSIGNED_ACCEPTED",
           "EPOCH_2015"]

#: The signing timestamp counts 10 us units since 2015-01-01 00:00 UTC (MAVLink 2's epoch).
EPOCH_2015 = 1420070400
#: Message ids accepted unsigned (ArduPilot's GCS_Signing accept list): RADIO_STATUS, RADIO.
UNSIGNED_ACCEPTED = frozenset({109, 166})
MSG_SETUP_SIGNING = 256


def passphrase_key(passphrase: str) -> bytes:
    """The 32-byte key of a passphrase: its SHA-256 (UTF-8), as MAVProxy's ``signing setup`` derives it."""
    if not isinstance(passphrase, str) or not passphrase:
        raise ParameterError("the signing passphrase must be a non-empty string")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def signing_timestamp(now: float | None = None) -> int:
    """The MAVLink 2 signing timestamp of wall time ``now`` (default: the clock): 10 us units since 2015."""
    t = time.time() if now is None else float(now)
    return int(max(t - EPOCH_2015, 0.0) * 100_000)


class SigningKey:
    """A MAVLink 2 signing key, which never shows itself (``repr`` names where it came from).

    Make one with :meth:`from_file` (a passphrase file only its owner can read) or
    :meth:`from_passphrase`.
    """

    __slots__ = ("_secret", "source")

    def __init__(self, secret: bytes, source: str = "a key") -> None:
        if not isinstance(secret, bytes | bytearray) or len(secret) != 32:
            raise ParameterError("a MAVLink 2 signing key is 32 bytes")
        self._secret = bytes(secret)
        self.source = source

    @classmethod
    def from_passphrase(cls, passphrase: str, source: str = "a passphrase") -> SigningKey:
        return cls(passphrase_key(passphrase), source)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> SigningKey:
        """The key of the passphrase in ``path`` (its first line). Refused (:class:`ParameterError`,
        one line naming the file, never its content): a missing or unreadable file, one its group
        or others may read or write (``chmod 600`` it), an empty passphrase."""
        p = Path(path)
        try:
            st = p.stat()
        except OSError as exc:
            raise ParameterError(f"signing key file {p}: {exc.strerror or exc}") from None
        if not stat.S_ISREG(st.st_mode):
            raise ParameterError(f"signing key file {p} is not a regular file")
        if os.name == "posix" and st.st_mode & 0o077:
            raise ParameterError(
                f"signing key file {p} is accessible by others (permissions {stat.S_IMODE(st.st_mode):04o}): a "
                f"signing key must be readable by its owner only, as ssh requires of a private key (chmod 600 {p})")
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeError) as exc:
            raise ParameterError(f"signing key file {p} cannot be read as text: {type(exc).__name__}") from None
        lines = text.splitlines()
        passphrase = lines[0] if lines else ""
        if not passphrase:
            raise ParameterError(f"signing key file {p} holds no passphrase (its first line is empty)")
        return cls(passphrase_key(passphrase), f"key file {p}")

    @property
    def secret(self) -> bytes:
        """The 32 key bytes (for pymavlink; never print them)."""
        return self._secret

    def __repr__(self) -> str:
        return f"SigningKey(from {self.source})"

    __str__ = __repr__

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SigningKey) and other._secret == self._secret

    def __hash__(self) -> int:
        return hash(self._secret)

    def __reduce__(self) -> Any:  # never pickled into a log or a worker by accident
        raise TypeError("a SigningKey is not pickled")


def _accept_unsigned(mav: Any, msg_id: int) -> bool:
    return msg_id in UNSIGNED_ACCEPTED


def enable(conn: Any, key: SigningKey, *, link_id: int | None = None) -> None:
    """Sign what ``conn`` (a pymavlink connection) sends with ``key``, the timestamp from the
    clock, and reject what it receives unsigned or badly signed (RADIO_STATUS and RADIO accepted
    unsigned)."""
    if not isinstance(key, SigningKey):
        raise ParameterError(f"key must be a SigningKey, got {type(key).__name__}")
    conn.setup_signing(key.secret, sign_outgoing=True, allow_unsigned_callback=_accept_unsigned,
                       initial_timestamp=signing_timestamp(), link_id=link_id)


def install(link: Any, key: SigningKey, *, timeout: float = 20.0) -> int:
    """Install ``key`` on the vehicle behind ``link`` (an open :class:`~rangedock.vehicle.link.MavlinkLink`):
    SETUP_SIGNING (the key, the timestamp from the clock) once a wall second, until a heartbeat of
    the autopilot comes signed with the key (our link checks it), or :class:`LinkError` after
    ``timeout`` wall seconds naming what the vehicle said. The link signs with the key from then
    on. Returns how many SETUP_SIGNING messages were sent.

    SETUP_SIGNING carries the key in the clear: send it over a link nobody else can listen to (USB,
    or SITL's first port), never over the radio.
    """
    sent = 0
    deadline = time.monotonic() + timeout
    last = -math.inf
    link.enable_signing(key)
    seen = [False]

    def watch(msg: Any) -> None:
        if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == link.target_system \
                and msg.get_srcComponent() == link.target_component and msg.get_signed():
            seen[0] = True

    link.add_listener(watch)
    try:
        while not seen[0]:
            now = time.monotonic()
            if now > deadline:
                texts = [t for _, _, t in list(link.statustexts)[-3:]]
                said = f" (vehicle said: {'; '.join(texts)})" if texts else ""
                raise LinkError(f"the vehicle on {link.connection!r} did not take the signing key within {timeout:g} s "
                                f"({sent} SETUP_SIGNING sent; no heartbeat came signed with it){said}")
            if now - last >= 1.0:
                last = now
                stamp = signing_timestamp()
                secret = list(key.secret)
                link.send(lambda mav, s=stamp, k=secret: mav.setup_signing_send(
                    link.target_system, link.target_component, k, s))
                sent += 1
            link.pump(0.05)
    finally:
        link.remove_listener(watch)
    return sent
