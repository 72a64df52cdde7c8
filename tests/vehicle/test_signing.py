"""MAVLink 2 signing without a vehicle: the key as MAVProxy derives it, the key file's rules, the
key never shown, and what a signing link accepts and refuses (pymavlink's own signing, fed real
frames)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from types import SimpleNamespace

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402

from rangedock.errors import ParameterError  # noqa: E402
from rangedock.vehicle.link import FrameCounts  # noqa: E402
from rangedock.vehicle.signing import EPOCH_2015, SigningKey, enable, passphrase_key, signing_timestamp  # noqa: E402


def _key_file(tmp_path: Path, text: str, mode: int = 0o600) -> Path:
    p = tmp_path / "signing.key"
    p.write_text(text, encoding="utf-8")
    p.chmod(mode)
    return p


def test_the_key_is_the_sha256_of_the_passphrase_and_never_shows(tmp_path: Path) -> None:
    f = _key_file(tmp_path, "correct horse battery staple\n")
    key = SigningKey.from_file(f)
    assert key.secret == hashlib.sha256(b"correct horse battery staple").digest()  # MAVProxy's derivation
    assert key == SigningKey.from_passphrase("correct horse battery staple")
    for shown in (repr(key), str(key), f"{key}"):
        assert key.secret.hex() not in shown and "horse" not in shown and str(f) in shown
    assert passphrase_key("x") != passphrase_key("y") and len(passphrase_key("x")) == 32
    assert signing_timestamp(EPOCH_2015 + 1.0) == 100_000  # 10 us units since 2015


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_a_key_file_others_can_read_is_refused_as_ssh_refuses_it(tmp_path: Path, mode: int) -> None:
    f = _key_file(tmp_path, "secret words\n", mode)
    with pytest.raises(ParameterError, match=rf"accessible by others \(permissions {mode:04o}\).*chmod 600") as info:
        SigningKey.from_file(f)
    assert "secret words" not in str(info.value)


def test_a_missing_or_empty_key_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="signing key file .*missing"):
        SigningKey.from_file(tmp_path / "missing")
    with pytest.raises(ParameterError, match="holds no passphrase"):
        SigningKey.from_file(_key_file(tmp_path, "\nsecond line\n"))


def _signing_parser(key: SigningKey) -> mav2.MAVLink:
    """A receiving pymavlink parser set up by :func:`enable`, as the link sets its connection up."""
    mav = mav2.MAVLink(None)
    mav.robust_parsing = True
    enable(SimpleNamespace(setup_signing=lambda *a, **k: mavutil.mavfile.setup_signing(
        SimpleNamespace(mav=mav), *a, **k)), key)
    return mav


def _frames(key: SigningKey | None, *, start: int = 0) -> tuple[bytes, bytes]:
    """A HEARTBEAT and a RADIO_STATUS from the vehicle (1, 1), signed with ``key`` (None: unsigned)."""
    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    if key is not None:
        enc.signing.secret_key, enc.signing.sign_outgoing = key.secret, True
        enc.signing.timestamp, enc.signing.link_id = signing_timestamp() + start, 0
    hb = bytes(enc.heartbeat_encode(2, 3, 0, 4, 4).pack(enc))
    radio = bytes(enc.radio_status_encode(200, 190, 100, 20, 30, 0, 0).pack(enc))
    return hb, radio


def test_a_signing_link_refuses_unsigned_and_badly_signed_messages_and_counts_them() -> None:
    ours, theirs = SigningKey.from_passphrase("ours"), SigningKey.from_passphrase("theirs")
    mav = _signing_parser(ours)
    counts = FrameCounts()

    def feed(data: bytes) -> list[str]:
        return [m.get_type() for m in (mav.parse_buffer(data) or []) if counts.sort(m, True) is not None]

    hb, radio = _frames(ours)
    assert feed(hb) == ["HEARTBEAT"] and feed(radio) == ["RADIO_STATUS"]
    forged_hb, forged_radio = _frames(None)
    assert feed(forged_hb) == []  # unsigned: refused
    assert feed(forged_radio) == ["RADIO_STATUS"]  # a radio's own report: accepted unsigned, as ArduPilot does
    other_hb, _ = _frames(theirs, start=10_000)
    assert feed(other_hb) == []  # signed with another key
    assert feed(hb) == []  # the same frame again: a replay (its timestamp is not newer)
    assert counts.signature_rejections == {"unsigned": 1, "bad signature": 2}
    assert counts.bad_bytes == 0 and counts.messages == 3  # refusals are not corruption
    # the outgoing side signs: a frame we send carries the 13-byte signature and verifies
    tx = mav2.MAVLink(None, srcSystem=255, srcComponent=191)
    enable(SimpleNamespace(setup_signing=lambda *a, **k: mavutil.mavfile.setup_signing(
        SimpleNamespace(mav=tx), *a, **k)), ours)
    frame = bytes(tx.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(tx))
    assert frame[2] & 0x01 and len(frame) == 10 + frame[1] + 2 + 13  # header, payload, checksum, signature
    rx = _signing_parser(ours)
    assert [m.get_type() for m in rx.parse_buffer(frame)] == ["COMMAND_LONG"]
