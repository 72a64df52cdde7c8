"""The LinkTrack (NLink) decoder: real frames against the values their publisher asserts, a
stream of every frame type with noise, split reads and corrupt frames, and any bytes at all."""

from __future__ import annotations

import itertools
import random
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rangedock.io.uwb import NlinkDecoder, decode_bytes, decode_chunks
from rangedock.io.uwb.nlink import (
    encode_anchor_frame0,
    encode_node_frame2,
    encode_node_frame3,
    encode_tag_frame0,
)

DATA = Path(__file__).resolve().parents[1] / "data" / "uwb" / "nlink_parser_frames.txt"


def _real() -> dict[str, bytes]:
    out = {}
    for line in DATA.read_text().splitlines():
        if line and not line.startswith("#"):
            name, hexes = line.split()
            out[name] = bytes.fromhex(hexes)
    return out


REAL = _real()
MM, HALF_DB = 0.001, 0.5


def _one(name: str):  # type: ignore[no-untyped-def]
    frames, counts = decode_bytes(REAL[name], "nlink")
    assert [f.frame for f in frames] == [name]
    assert counts.skipped_bytes == 0 and counts.bad_checksum == 0
    return frames[0]


# Expected values: nooploop-dev/nlink_parser test/test_nlink_parser.cpp (BSD 3-Clause), the
# assertions on the same frames (tests/data/uwb/README.md).

def test_node_frame2_real_capture() -> None:
    f = _one("node_frame2")
    assert (f.local_time_ms, f.system_time_ms) == (9157, 1926842)
    assert f.voltage_v == pytest.approx(4.973, abs=MM)
    assert f.position_m == pytest.approx((2.782, -0.033, 1.0), abs=MM)
    want = [(0, 3.179, -88.5, -79.5), (1, 5.548, -90.0, -80.5), (2, 6.728, -101.0, -79.5), (3, 4.651, -99.0, -80.0)]
    assert len(f.ranges) == 4
    for r, (i, d, fp, rx) in zip(f.ranges, want, strict=True):
        assert r.id == i and r.anchor_id == i and r.tag_id == 1
        assert r.range_m == pytest.approx(d, abs=MM)
        assert r.fp_rssi_dbm == pytest.approx(fp, abs=HALF_DB) and r.rx_rssi_dbm == pytest.approx(rx, abs=HALF_DB)


def test_node_frame3_real_capture() -> None:
    f = _one("node_frame3")
    assert (f.local_time_ms, f.system_time_ms) == (463352, 7262319)
    assert f.voltage_v == pytest.approx(4.954, abs=MM)
    want = [(2.85, -90.5, -79.5), (6.051, -91.0, -80.0), (7.304, -85.0, -79.5), (5.35, -92.0, -80.0)]
    for k, (r, (d, fp, rx)) in enumerate(zip(f.ranges, want, strict=True)):
        assert r.id == k and r.range_m == pytest.approx(d, abs=MM)
        assert r.fp_rssi_dbm == pytest.approx(fp, abs=HALF_DB) and r.rx_rssi_dbm == pytest.approx(rx, abs=HALF_DB)
    assert f.to_dict()["ranges"][0] == {"id": 0, "range_m": 2.85, "fp_rssi_dbm": -90.5, "rx_rssi_dbm": -79.5}


def test_tag_frame0_real_capture() -> None:
    f = _one("tag_frame0")
    assert (f.local_time_ms, f.system_time_ms) == (44556, 71627)
    assert f.voltage_v == pytest.approx(4.948, abs=MM)
    assert f.position_m == pytest.approx((2.702, -0.091, 1.0), abs=MM)
    assert [r.range_m for r in f.ranges] == pytest.approx([3.125, 5.539, 6.861, 4.684, 0, 0, 0, 0], abs=MM)
    assert [r.valid for r in f.ranges] == [True] * 4 + [False] * 4
    assert f.role == "tag" and f.node_id == 1


def test_anchor_frame0_real_capture() -> None:
    f = _one("anchor_frame0")
    assert (f.local_time_ms, f.system_time_ms) == (33313, 32000)
    assert f.voltage_v == pytest.approx(4.995, abs=MM)
    by_tag: dict[int, list[float]] = {}
    for r in f.ranges:
        by_tag.setdefault(r.tag_id, []).append(r.range_m)  # type: ignore[arg-type]
    # the 28 empty slots (id 0xFF, the rest of the slot is whatever the module left there) are skipped
    assert sorted(by_tag) == [0, 2]
    assert by_tag[0] == pytest.approx([3.64, 3.34, 4.9, 4.93, 0, 0, 0, 0], abs=MM)
    assert by_tag[2] == pytest.approx([3.18, 2.98, 5.3, 5.31, 0, 0, 0, 0], abs=MM)


def test_protocol_edges_signed_24_bit_and_rssi() -> None:
    # a negative distance (the module's "no fix" can be), the 24-bit limits, RSSI 0 and 255
    raw = encode_node_frame3([(1, 7, -0.001, 0.0, -127.5), (1, 8, 8388.607, -0.5, -1.0), (1, 9, -8388.608, 0, 0)])
    (f,), _ = decode_bytes(raw, "nlink")
    assert [r.range_m for r in f.ranges] == [-0.001, 8388.607, -8388.608]
    assert [r.rx_rssi_dbm for r in f.ranges] == [-127.5, -1.0, 0.0]
    assert not f.ranges[0].valid and f.ranges[1].valid


def _stream_parts() -> list[tuple[str, bytes]]:
    nf3 = [encode_node_frame3([(1, 0, 3.0 + 0.01 * k, -80, -78), (1, 1, 4.5, -85.5, -79)], node_id=2,
                              local_time_ms=100 * k, system_time_ms=1000 + 100 * k) for k in range(20)]
    nf2 = [encode_node_frame2([(1, 0, 2.0 + 0.02 * k, -90, -80)], node_id=2, system_time_ms=5000 + k) for k in range(5)]
    tf0 = [encode_tag_frame0([1.0, 2.0, 3.0, 0.0], node_id=3, system_time_ms=k) for k in range(5)]
    af0 = [encode_anchor_frame0([(3, [1.25, 2.5]), (4, [3.75])], system_time_ms=k) for k in range(2)]
    parts = [("node_frame3", f) for f in nf3] + [("node_frame2", f) for f in nf2]
    parts += [("tag_frame0", f) for f in tf0] + [("anchor_frame0", f) for f in af0]
    random.Random(1).shuffle(parts)
    return parts


def test_stream_with_noise_split_reads_and_a_corrupt_frame() -> None:
    rng = random.Random(7)
    parts = _stream_parts()
    bad_index = 5
    stream = bytearray()
    expected = []
    for k, (name, raw) in enumerate(parts):
        stream += bytes(rng.choice([0x00, 0x13, 0xEE, 0x42]) for _ in range(rng.randrange(0, 9)))  # noise: no 0x55
        if k == bad_index:
            if name == "anchor_frame0":
                raw = raw[:-1] + b"\x00"  # its end byte is its only check
            else:
                raw = raw[:10] + bytes([raw[10] ^ 0x01]) + raw[11:]
        else:
            expected.append((name, raw))
        stream += raw
    stream += b"\x55\x02\x0a\x00\x01\x02\x03\x04\x05" + bytes([(0x55 + 0x02 + 0x0A + 1 + 2 + 3 + 4 + 5) & 0xFF])
    dec = NlinkDecoder()
    frames = []
    i = 0
    while i < len(stream):  # reads of 1 to 40 bytes, as a serial port delivers them
        step = rng.randrange(1, 41)
        frames += dec.feed(stream[i:i + step])
        i += step
    frames += dec.flush()
    assert [f.frame for f in frames] == [n for n, _ in expected]
    whole, _ = decode_bytes(bytes(stream), "nlink")
    assert frames == whole  # the split does not change a thing
    assert dec.counts.bad_checksum == 1
    assert dec.counts.unknown == {"0x5502": 1}
    assert dec.counts.good == len(parts) - 1
    assert dec.pending == 0


def test_a_lying_length_field_is_counted_and_the_next_frame_found() -> None:
    good = encode_node_frame3([(1, 0, 3.0, -80, -80)], system_time_ms=1)
    for lie in (0, 3, 21, good[2] + 7, 4095, 65535):
        bad = bytearray(good)
        bad[2:4] = lie.to_bytes(2, "little")
        frames, counts = decode_bytes(bytes(bad) + good, "nlink")
        assert [f.system_time_ms for f in frames] == [1], lie
        assert counts.bad_length + counts.bad_checksum >= 1
    # a live stream is not held up by a lie the node count contradicts
    bad = bytearray(good)
    bad[2:4] = (4000).to_bytes(2, "little")
    dec = NlinkDecoder()
    assert len(dec.feed(bytes(bad) + good)) == 1 and dec.counts.bad_length == 1


@given(st.binary(max_size=3000), st.lists(st.integers(1, 200), max_size=30))
def test_any_bytes_in_any_split_never_raise_and_decode_the_same(data: bytes, cuts: list[int]) -> None:
    whole, counts = decode_bytes(data, "nlink")
    at = [0, *itertools.accumulate(cuts)]
    frames, _ = decode_chunks([data[a:b] for a, b in zip(at, at[1:], strict=False)] + [data[at[-1]:]], "nlink")
    assert frames == whole
    assert counts.skipped_bytes <= len(data)


@given(st.lists(st.tuples(st.integers(0, 6), st.integers(0, 255), st.integers(-(1 << 23), (1 << 23) - 1),
                          st.integers(0, 255), st.integers(0, 255)), max_size=40),
       st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1), st.binary(max_size=50))
def test_any_node_frame_round_trips_after_noise(nodes, local, system, noise) -> None:  # type: ignore[no-untyped-def]
    spec = [(r, i, d / 1000, -fp / 2, -rx / 2) for r, i, d, fp, rx in nodes]
    raw = encode_node_frame3(spec, local_time_ms=local, system_time_ms=system)
    frames, _ = decode_bytes(noise.replace(b"\x55", b"") + raw, "nlink")
    assert len(frames) == 1
    f = frames[0]
    assert (f.local_time_ms, f.system_time_ms) == (local, system)
    assert [(r.id, round(r.range_m * 1000), r.fp_rssi_dbm, r.rx_rssi_dbm) for r in f.ranges] == [
        (i, d, -fp / 2, -rx / 2) for _, i, d, fp, rx in nodes]


_FRAMES = [encode_node_frame2([(1, 0, 3.0, -80, -80)] * 3), encode_node_frame3([(1, 1, 2.0, -80, -80)] * 2),
           encode_tag_frame0([1.0, 2.0, 3.0]), encode_anchor_frame0([(1, [1.0, 2.0])])]


@given(st.lists(st.tuples(st.sampled_from(range(len(_FRAMES))), st.lists(st.tuples(st.integers(0, 895),
                                                                                    st.integers(0, 255)), max_size=3)),
                min_size=1, max_size=8),
       st.lists(st.integers(1, 300), max_size=20))
def test_corrupted_frames_in_any_split_decode_the_same_and_the_untouched_ones_all(parts, cuts) -> None:  # type: ignore[no-untyped-def]
    stream, untouched = bytearray(), 0
    for which, hits in parts:
        raw = bytearray(_FRAMES[which])
        for at, value in hits:
            raw[at % len(raw)] = value
        untouched += raw == _FRAMES[which]
        stream += raw
    data = bytes(stream)
    whole, counts = decode_bytes(data, "nlink")
    at = [0, *itertools.accumulate(cuts)]
    split, _ = decode_chunks([data[a:b] for a, b in zip(at, at[1:], strict=False)] + [data[at[-1]:]], "nlink")
    assert split == whole
    # a corrupted frame is skipped a byte at a time, so it does not swallow the frames after it
    # (bytes that happen to make a good frame of their own give more, not fewer; only a false
    # header whose claimed length, node count and checksum all come out right could, about one
    # corruption in 10^4, none in these examples)
    assert len(whole) >= untouched


def test_a_stream_joined_mid_frame_counts_the_tail_as_joined_not_skipped() -> None:
    # a module streams from power-on: the reader that opens the port meets the tail of a frame
    frame = encode_node_frame2([(1, 3, 10.0, -88.0, -80.0)], node_id=5, local_time_ms=100, system_time_ms=100)
    noise = b"\x00\x55\x05\xff"
    dec = NlinkDecoder()
    frames = dec.feed(frame[53:] + frame + noise + frame)
    assert len(frames) == 2
    c = dec.counts.to_dict()["counts"]
    assert c["joined_bytes"] == len(frame) - 53  # the tail before the first good frame
    assert c["skipped_bytes"] == len(noise)  # the noise between two good frames is corruption
    # a backlog dropped (discard_input): the stream is joined again, the cut frame not corruption
    dec.feed(frame[:40])
    dec.reset()
    assert len(dec.feed(frame[40:] + frame)) == 1
    c = dec.counts.to_dict()["counts"]
    assert c["joined_bytes"] == len(frame) - 53 + 40 + len(frame) - 40 and c["skipped_bytes"] == len(noise)


def test_bytes_that_never_make_a_frame_stay_skipped() -> None:
    dec = NlinkDecoder()
    dec.feed(b"\x01\x02\x03" * 50)
    assert dec.counts.skipped_bytes == 150 and dec.counts.joined_bytes == 0
