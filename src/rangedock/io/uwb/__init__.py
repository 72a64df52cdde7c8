"""UWB module protocols: incremental decoders of the bytes a module sends (no serial port here).

* ``nlink``: Nooploop LinkTrack (NodeFrame2, NodeFrame3, TagFrame0, AnchorFrame0), :mod:`.nlink`.
* ``dwm1001``: Qorvo/Decawave DWM1001 (``dwm_loc_get`` TLV responses, shell ``lec`` lines), :mod:`.dwm1001`.

``decoder(protocol)`` makes one; ``decode_bytes(data, protocol)`` decodes a whole capture;
``write_ranges_csv`` writes the ranges in the range log's columns (docs/uwb.md).
"""

from __future__ import annotations

from collections.abc import Iterable

from .base import ROLES, DecoderCounts, StreamDecoder, UwbFrame, UwbRange, ranges_of
from .dwm1001 import Dwm1001Decoder
from .export import frames_to_rows, write_frames_json, write_ranges_csv
from .nlink import NlinkDecoder

__all__ = ["UwbRange", "UwbFrame", "DecoderCounts", "StreamDecoder", "NlinkDecoder", "Dwm1001Decoder", "ROLES",
           "PROTOCOLS", "decoder", "ranges_of", "decode_bytes", "decode_chunks", "frames_to_rows", "write_ranges_csv",
           "write_frames_json"]

#: The protocols by name.
PROTOCOLS: dict[str, type[StreamDecoder]] = {"nlink": NlinkDecoder, "dwm1001": Dwm1001Decoder}


def decoder(protocol: str) -> StreamDecoder:
    """A fresh incremental decoder of ``protocol`` ("nlink" or "dwm1001")."""
    try:
        return PROTOCOLS[protocol]()
    except KeyError:
        raise ValueError(f"unknown UWB protocol {protocol!r}; known: {', '.join(PROTOCOLS)}") from None


def decode_chunks(chunks: Iterable[bytes], protocol: str) -> tuple[list[UwbFrame], DecoderCounts]:
    """Every frame of a stream given as the reads that delivered it (any split decodes the same),
    and the decoder's counts; the last chunk ends the stream."""
    dec = decoder(protocol)
    frames: list[UwbFrame] = []
    for chunk in chunks:
        frames += dec.feed(chunk)
    frames += dec.flush()
    return frames, dec.counts


def decode_bytes(data: bytes, protocol: str) -> tuple[list[UwbFrame], DecoderCounts]:
    """Every frame of a whole capture, and the decoder's counts (the end of the data ends the stream)."""
    return decode_chunks([data], protocol)
