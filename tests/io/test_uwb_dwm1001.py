"""The DWM1001 decoder: ``dwm_loc_get`` TLV responses (tag and anchor), shell ``lec`` lines, both
in one stream with noise, split reads and broken responses, and any bytes at all."""

from __future__ import annotations

import itertools
import random
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rangedock.io.uwb import Dwm1001Decoder, decode_bytes, decode_chunks
from rangedock.io.uwb.dwm1001 import encode_lec_line, encode_loc_get_response

ANCHORS = [(0x0C2A, 2.891, 95, (0.0, 0.0, 2.0)), (0x0D37, 2.244, 88, (3.0, 0.0, 2.0)),
           (0xC51F, 2.462, 100, (3.0, 3.0, 2.0))]


def test_tag_loc_get_by_the_api_guide_layout() -> None:
    # written out by hand from the guide (5.3.10): OK, position TLV, distances with anchor positions
    raw = bytes.fromhex("400100" "410d" "e8030000" "d0070000" "f4010000" "55")
    raw += bytes([0x49, 1 + 20, 1]) + struct.pack("<HIB", 0x2B1C, 4321, 77) + struct.pack("<iiiB", -1000, 2500, 0, 64)
    (f,), counts = decode_bytes(raw, "dwm1001")
    assert f.frame == "dwm_loc_get" and f.role == "tag"
    assert f.position_m == (1.0, 2.0, 0.5)
    (r,) = f.ranges
    assert (r.id, r.anchor_id, r.tag_id, r.quality) == (0x2B1C, 0x2B1C, None, 77)
    assert r.range_m == 4.321
    assert counts.skipped_bytes == 0
    assert f.to_dict() == {"frame": "dwm_loc_get", "role": "tag", "position_m": [1.0, 2.0, 0.5],
                           "ranges": [{"id": 0x2B1C, "range_m": 4.321, "quality": 77}]}


def test_anchor_loc_get_carries_tag_addresses() -> None:
    raw = bytes.fromhex("400100" "410d") + struct.pack("<iiiB", 0, 0, 2000, 100)
    raw += bytes([0x48, 1 + 13 * 2, 2]) + struct.pack("<QIB", 0xDECA0000000012AB, 1500, 90)
    raw += struct.pack("<QIB", 0xDECA000000003344, 2750, 80)
    (f,), _ = decode_bytes(raw, "dwm1001")
    assert f.role == "anchor"
    assert [(r.tag_id, r.range_m, r.quality) for r in f.ranges] == [(0xDECA0000000012AB, 1.5, 90),
                                                                    (0xDECA000000003344, 2.75, 80)]


def test_lec_lines() -> None:
    line = (b"DIST,3,AN0,0C2A,0.00,0.00,2.00,2.89,AN1,0D37,3.00,0.00,2.00,2.24,AN2,C51F,3.00,3.00,2.00,2.46,"
            b"POS,1.61,1.53,0.56,66\r\n")
    (f,), counts = decode_bytes(line, "dwm1001")
    assert f.frame == "lec" and f.position_m == (1.61, 1.53, 0.56)
    assert [(r.id, r.range_m) for r in f.ranges] == [(0x0C2A, 2.89), (0x0D37, 2.24), (0xC51F, 2.46)]
    (g,), _ = decode_bytes(b"DIST,1,AN0,0C2A,0.00,0.00,2.00,2.89\r\n", "dwm1001")
    assert g.position_m is None and g.ranges[0].range_m == 2.89
    _, counts = decode_bytes(b"DIST,2,AN0,0C2A,0.00,0.00,2.00,2.89\r\n", "dwm1001")  # count says 2, one given
    assert counts.malformed == 1 and counts.good == 0


def test_mixed_stream_with_shell_text_noise_split_reads_and_broken_responses() -> None:
    rng = random.Random(3)
    stream = bytearray(b"\r\r\ndwm> lec\r\n")
    want = []
    for k in range(30):
        anchors = [(a, d + 0.01 * k, q, p) for a, d, q, p in ANCHORS]
        if k % 2:
            stream += encode_lec_line(anchors, position_m=(1.0, 1.0, 0.5))
            want.append(("lec", [round(a[1], 2) for a in anchors]))
        else:
            stream += encode_loc_get_response(anchors)
            want.append(("dwm_loc_get", [round(a[1], 3) for a in anchors]))
        stream += bytes(rng.randrange(0x60, 0x7F) for _ in range(rng.randrange(0, 6)))
    stream += b"\x40\x01\x04"  # busy
    lie = bytearray(encode_loc_get_response(ANCHORS))
    lie[19] += 20  # the distance list's length contradicts its count
    stream += lie + encode_loc_get_response(ANCHORS[:1])
    want.append(("dwm_loc_get", [ANCHORS[0][1]]))
    dec = Dwm1001Decoder()
    frames, i = [], 0
    while i < len(stream):
        step = rng.randrange(1, 30)
        frames += dec.feed(stream[i:i + step])
        i += step
    frames += dec.flush()
    got = [(f.frame, [r.range_m for r in f.ranges]) for f in frames]
    assert len(got) == len(want)
    for (gn, gd), (wn, wd) in zip(got, want, strict=True):
        assert gn == wn and gd == pytest.approx(wd, abs=1e-9)
    assert dec.counts.unknown["error 4"] == 1 and dec.counts.bad_length == 1


@given(st.binary(max_size=2000), st.lists(st.integers(1, 100), max_size=30))
def test_any_bytes_in_any_split_never_raise_and_decode_the_same(data: bytes, cuts: list[int]) -> None:
    whole, _ = decode_bytes(data, "dwm1001")
    at = [0, *itertools.accumulate(cuts)]
    frames, _ = decode_chunks([data[a:b] for a, b in zip(at, at[1:], strict=False)] + [data[at[-1]:]], "dwm1001")
    assert frames == whole


@given(st.lists(st.tuples(st.integers(0, 0xFFFF), st.integers(0, 2**32 - 1), st.integers(0, 100)), max_size=12),
       st.binary(max_size=40))
def test_any_loc_get_round_trips(entries, noise) -> None:  # type: ignore[no-untyped-def]
    anchors = [(a, d / 1000, q, (0.0, 0.0, 0.0)) for a, d, q in entries]
    raw = encode_loc_get_response(anchors)
    frames, _ = decode_bytes(noise.replace(b"\x40", b"").replace(b"D", b"") + raw, "dwm1001")
    assert [(r.id, round(r.range_m * 1000), r.quality) for r in frames[-1].ranges] == entries


def test_a_stream_joined_mid_response_counts_the_tail_as_joined() -> None:
    raw = encode_loc_get_response(ANCHORS)
    dec = Dwm1001Decoder()
    assert len(dec.feed(raw[7:] + raw + raw)) == 2
    assert dec.counts.joined_bytes == len(raw) - 7 and dec.counts.skipped_bytes == 0
