"""Containers (issue #19): MCAP CRCs written and checked, chunks without CRC parsed strictly, a damaged
summary ignored, ROS2 metadata listing a file twice, sqlite3 messages of unknown topics, and lengths
read from a file checked against it before anything is allocated."""

from __future__ import annotations

import json
import sqlite3
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pandas as pd
import pytest
from mcap.records import Chunk, DataEnd, Footer
from mcap.stream_reader import StreamReader

from fipp_cli.recordings import mcap_records as mr
from fipp_cli.recordings.registry import open_recording
from tests.recfactory import make_recording
from tests.robustness.classes import assert_refused, assert_warned, fipp, warning_lines
from tests.robustness.derive import ROS2_BAG, SAMPLES, copy_input, rewrite

ISSUE_FLIP = 2175494  # the byte of double_flow_ros2.mcap whose flip dropped 8 track messages in silence


# -- helpers: the structure of an MCAP file -------------------------------------------------

def top_records(path: Path) -> list[tuple[int, int, int]]:
    """(offset, opcode, content length) of every top-level record up to the footer."""
    out = []
    with open(path, "rb") as fh:
        size = path.stat().st_size
        pos = 8
        while True:
            op, content = mr.record_at(fh, pos, size)
            out.append((pos, op, len(content)))
            if op == mr.OP_FOOTER:
                return out
            pos += 9 + len(content)


def chunk_heads(path: Path) -> list[mr.ChunkHead]:
    data = path.read_bytes()
    return [mr.chunk_head(data[o + 9:o + 9 + n], o) for o, op, n in top_records(path) if op == mr.OP_CHUNK]


def summary_start(path: Path) -> int:
    data = path.read_bytes()
    return int(struct.unpack_from("<Q", data, len(data) - 8 - mr.FOOTER_BYTES + 9)[0])


def strip_crcs(path: Path) -> Path:
    """Zero every CRC field (chunks, data section, summary): what rosbags' writer leaves."""
    data = bytearray(path.read_bytes())
    for o, op, _ in top_records(path):
        if op in (mr.OP_CHUNK, mr.OP_DATA_END):
            struct.pack_into("<I", data, o + 9 + (24 if op == mr.OP_CHUNK else 0), 0)
    struct.pack_into("<I", data, len(data) - 8 - mr.FOOTER_BYTES + 25, 0)
    path.write_bytes(bytes(data))
    return path


def message_positions(path: Path, head: mr.ChunkHead) -> list[tuple[int, int]]:
    """(file offset, channel id) of each message record inside the uncompressed chunk ``head``."""
    assert head.compression == ""
    raw = path.read_bytes()[head.data_offset:head.data_offset + head.compressed_size]
    out, pos = [], 0
    while pos < len(raw):
        op, length = struct.unpack_from("<BQ", raw, pos)
        if op == mr.OP_MESSAGE:
            out.append((head.data_offset + pos, struct.unpack_from("<H", raw, pos + 9)[0]))
        pos += 9 + length
    return out


def patch(path: Path, offset: int, fmt: str, value: int) -> Path:
    data = bytearray(path.read_bytes())
    struct.pack_into(fmt, data, offset, value)
    path.write_bytes(bytes(data))
    return path


def tracks(session: Path) -> pd.DataFrame:
    return pd.read_parquet(session / "tracks.parquet").sort_values(["t", "track_id"]).reset_index(drop=True)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Small recordings: an MCAP and a ROS2 bag (zstd); 8 s of the ROS2 sample in uncompressed chunks
    without CRCs (what rosbags wrote before fipp added them)."""
    root = tmp_path_factory.mktemp("small")
    make_recording(root / "rec.mcap", "mcap", frames=20)
    make_recording(root / "bag2", "ros2", frames=20)
    rewrite(ROS2_BAG, root / "plain2", "ros2", compress=False, until_s=8.0)
    strip_crcs(root / "plain2" / "plain2.mcap")
    return {"mcap": root / "rec.mcap", "ros2": root / "bag2", "plain2": root / "plain2"}


@pytest.fixture(scope="module")
def small_tracks(small: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    s = tmp_path_factory.mktemp("ref") / "s"
    assert fipp("ingest", small["mcap"], "-o", s).exit_code == 0
    return tracks(s)


# -- 1. CRCs in every MCAP fipp writes, and chunks without them --------------------------------

@pytest.mark.parametrize("fmt", ["ros2", "mcap", "mcap-ros1"])
def test_every_mcap_fipp_writes_carries_chunk_data_and_summary_crcs(tmp_path: Path, fmt: str) -> None:
    rec = tmp_path / "rec"
    make_recording(rec, fmt, frames=5)
    f = next(rec.glob("*.mcap")) if rec.is_dir() else rec
    with open(f, "rb") as fh:  # the mcap library checks chunk and data section CRCs as it reads
        records = list(StreamReader(fh, skip_magic=False, emit_chunks=True, validate_crcs=True).records)
    crcs = [r.uncompressed_crc for r in records if isinstance(r, Chunk)]
    crcs += [r.data_section_crc for r in records if isinstance(r, DataEnd)]
    crcs += [r.summary_crc for r in records if isinstance(r, Footer)]
    assert len(crcs) >= 3 and all(crcs), crcs


@pytest.mark.parametrize("name", ["chaotic.mcap", "intersection.mcap", "raw_lidar.mcap",
                                  "double_flow_ros2/double_flow_ros2.mcap",
                                  "replay_zara01_ros2/replay_zara01_ros2.mcap"])
def test_every_committed_sample_mcap_carries_crcs_that_match(name: str) -> None:
    f = SAMPLES / name
    data = f.read_bytes()
    heads = chunk_heads(f)
    assert heads and all(h.crc for h in heads)
    for h in heads:
        raw = mr.decompress(h, data[h.data_offset:h.data_offset + h.compressed_size])
        assert zlib.crc32(raw) == h.crc
    foot = len(data) - 8 - mr.FOOTER_BYTES
    start, _, crc = struct.unpack_from("<QQI", data, foot + 9)
    assert crc == zlib.crc32(data[start:foot + 25])


def test_the_issue_byte_flip_in_the_ros2_sample_is_refused_or_skipped_under_salvage(tmp_path: Path) -> None:
    rec = copy_input(ROS2_BAG, tmp_path / "ros2")
    inner = rec / "double_flow_ros2.mcap"
    patch(inner, ISSUE_FLIP, "<B", inner.read_bytes()[ISSUE_FLIP] ^ 0x10)
    line = assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), inner, "crc validation failed", "at byte 1678678",
                          "--salvage")
    assert "double_flow_ros2.mcap" in line
    assert not (tmp_path / "s").exists()
    r = fipp("ingest", rec, "-o", tmp_path / "s", "--salvage")
    assert_warned(r, str(inner), "the file is complete", "1 damaged chunk(s) skipped", "chunk at byte 1678678")


def _ros2_without_crcs(tmp_path: Path, small: dict[str, Path]) -> tuple[Path, Path, mr.ChunkHead]:
    rec = copy_input(small["plain2"], tmp_path / "plain2")
    inner = rec / "plain2.mcap"
    heads = chunk_heads(inner)
    head = heads[1]  # a middle chunk: skipping it leaves the others
    assert len(heads) >= 3 and head.crc == 0 and head.compression == ""
    return rec, inner, head


def test_a_chunk_without_crc_holding_an_unknown_record_is_refused_or_skipped(
        tmp_path: Path, small: dict[str, Path]) -> None:
    rec, inner, head = _ros2_without_crcs(tmp_path, small)
    where, _ = message_positions(inner, head)[3]
    patch(inner, where, "<B", 0x07)  # a message record's opcode flipped: rosbags skipped such a record silently
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), inner, "opcode 0x7 inside a chunk without CRC",
                   f"at byte {head.offset}")
    r = fipp("ingest", rec, "-o", tmp_path / "s", "--salvage")
    line = assert_warned(r, str(inner), "1 damaged chunk(s) skipped", f"chunk at byte {head.offset}")
    assert "opcode 0x7" in line


def test_a_message_moved_to_an_unknown_channel_in_a_chunk_without_crc_is_refused(
        tmp_path: Path, small: dict[str, Path]) -> None:
    rec, inner, head = _ros2_without_crcs(tmp_path, small)
    where, _ = message_positions(inner, head)[5]
    patch(inner, where + 9, "<H", 999)
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), inner, "a message of unknown channel 999",
                   f"at byte {head.offset}")


def test_a_message_stamp_changed_inside_a_chunk_without_crc_disagrees_with_its_index(
        tmp_path: Path, small: dict[str, Path]) -> None:
    rec, inner, head = _ros2_without_crcs(tmp_path, small)
    where, _ = message_positions(inner, head)[-1]
    stamp = struct.unpack_from("<Q", inner.read_bytes(), where + 9 + 6)[0]
    patch(inner, where + 9 + 6, "<Q", stamp - 1)  # still inside the chunk's time range
    line = assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), inner, "disagrees with its message index")
    assert f"at byte {head.offset}" in line


def test_a_chunk_without_crc_that_does_not_decompress_is_refused(tmp_path: Path) -> None:
    rec = copy_input(ROS2_BAG, tmp_path / "ros2")
    inner = strip_crcs(rec / "double_flow_ros2.mcap")
    head = chunk_heads(inner)[1]
    data = bytearray(inner.read_bytes())
    for k in range(head.data_offset, head.data_offset + 4):  # the zstd frame's magic
        data[k] ^= 0x5A
    inner.write_bytes(bytes(data))
    with pytest.raises(Exception) as err, open_recording(rec) as r:
        for _ in r.messages([t.name for t in r.topics()]):
            pass
    assert f"at byte {head.offset}" in str(err.value) and str(inner) in str(err.value)
    assert "does not decompress" in str(err.value)
    assert type(err.value).__name__ == "BadInputError"


# -- 2. a damaged summary ----------------------------------------------------------------------

@pytest.mark.parametrize("with_crc", [True, False])
def test_a_damaged_summary_is_ignored_with_a_warning_and_the_data_read_from_start_to_end(
        tmp_path: Path, small: dict[str, Path], small_tracks: pd.DataFrame, with_crc: bool) -> None:
    rec = copy_input(small["mcap"], tmp_path / "rec.mcap")
    if not with_crc:
        strip_crcs(rec)
    start = summary_start(rec)
    data = rec.read_bytes()
    assert data[start] == mr.OP_SCHEMA
    patch(rec, start + 9 + 2 + 4 + 2, "<B", 0xFF)  # inside the first schema's name: UnicodeDecodeError before
    r = fipp("info", rec, "--json")
    assert_warned(r, str(rec), "MCAP summary section is damaged", "read from start to end")
    info = json.loads(r.stdout)
    counts = {t["name"]: t["count"] for t in info["topics"]}
    assert counts["/tracks"] == 20 and info["duration_s"] == pytest.approx(1.9, abs=1e-6)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_warned(r, str(rec), "MCAP summary section is damaged")
    assert len([ln for ln in warning_lines(r) if "summary" in ln]) == 1
    pd.testing.assert_frame_equal(tracks(tmp_path / "s"), small_tracks, check_exact=False, atol=1e-9)


def test_a_footer_pointing_past_the_file_is_a_damaged_summary(tmp_path: Path, small: dict[str, Path]) -> None:
    rec = copy_input(small["mcap"], tmp_path / "rec.mcap")
    patch(rec, rec.stat().st_size - 8 - mr.FOOTER_BYTES + 9, "<Q", 1 << 50)
    line = assert_warned(fipp("info", rec), str(rec), "MCAP summary section is damaged", "outside the file")
    assert str(1 << 50) in line


def test_a_chunk_index_disagreeing_with_its_chunk_is_refused_when_the_summary_crc_holds(
        tmp_path: Path, small: dict[str, Path]) -> None:
    rec = copy_input(small["mcap"], tmp_path / "rec.mcap")
    head = chunk_heads(rec)[0]
    patch(rec, head.offset + 9 + 16, "<Q", head.uncompressed_size + 1)  # the chunk's own header lies
    assert_refused(fipp("info", rec), rec, "header disagrees with the summary's chunk index", f"at byte {head.offset}")


# -- 3. metadata.yaml listing a storage file twice --------------------------------------------

@pytest.mark.parametrize("fmt", ["ros2", "ros2-sqlite3"])
def test_metadata_listing_its_storage_file_twice_is_refused_naming_metadata_yaml(tmp_path: Path, fmt: str) -> None:
    rec = tmp_path / "bag"
    make_recording(rec, fmt, frames=3)
    meta = rec / "metadata.yaml"
    (name,) = [f.name for f in rec.iterdir() if f.suffix in (".mcap", ".db3")]
    text = meta.read_text()
    assert f"  - {name}\n" in text
    meta.write_text(text.replace(f"  - {name}\n", f"  - {name}\n  - {name}\n", 1))
    for args in (("info", rec), ("ingest", rec, "-o", tmp_path / "s")):
        assert_refused(fipp(*args), meta, f"lists the storage file '{name}' twice", "relative_file_paths")


def test_metadata_listing_a_missing_storage_file_is_refused(tmp_path: Path) -> None:
    rec = tmp_path / "bag"
    make_recording(rec, "ros2", frames=3)
    (rec / "bag.mcap").rename(rec / "other.mcap")
    assert_refused(fipp("info", rec), rec / "metadata.yaml", "'bag.mcap'", "not a file in the bag's folder")


# -- 4. sqlite3 messages of an unknown topic_id ---------------------------------------------

@pytest.mark.parametrize("bare", [False, True])
def test_sqlite_messages_of_unknown_topic_id_are_counted_and_warned(tmp_path: Path, bare: bool) -> None:
    rec = tmp_path / "bag"
    make_recording(rec, "ros2-sqlite3", frames=10)
    db3 = next(rec.glob("*.db3"))
    con = sqlite3.connect(db3)
    total = con.execute("SELECT COUNT(*) FROM messages").fetchone()[0]
    con.execute("UPDATE messages SET topic_id = 999 WHERE id IN (SELECT id FROM messages ORDER BY id LIMIT 3)")
    con.commit()
    con.close()
    target = db3 if bare else rec
    line = assert_warned(fipp("info", target), str(db3), f"3 messages of unknown topic_id in {db3.name}",
                         f"of {total}")
    assert "are not read" in line


# -- 5. lengths checked against the file before allocating --------------------------------------

_UNDER_LIMIT = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (4_000_000_000, 4_000_000_000))
from fipp_cli.cli.main import cli
cli(sys.argv[1:])
"""


def _info_under_4gb(rec: Path) -> subprocess.CompletedProcess[str]:
    """``fipp info`` in a child with a 4 GB address-space limit (``ulimit -v 4000000``)."""
    return subprocess.run([sys.executable, "-c", _UNDER_LIMIT, "info", str(rec)], capture_output=True, text=True,
                          timeout=120, cwd=Path(__file__).resolve().parents[2])


def _one_error(p: subprocess.CompletedProcess[str], rec: Path, *causes: str) -> str:
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2, p.stderr
    errors = [ln for ln in lines if ln.startswith("fipp: error:")]
    assert len(errors) == 1 and len(lines) - len(errors) == len([ln for ln in lines if "warning" in ln]), p.stderr
    assert "MemoryError" not in p.stderr and "Traceback" not in p.stderr
    assert str(rec) in errors[0]
    for c in causes:
        assert c in errors[0], (c, errors[0])
    return errors[0]


@pytest.mark.parametrize("case", ["chunk-length", "compressed-size", "uncompressed-size", "inner-record",
                                  "schema-data"])
def test_mcap_lengths_beyond_the_file_are_refused_naming_the_offset_under_a_4gb_limit(
        tmp_path: Path, small: dict[str, Path], case: str) -> None:
    src = small["plain2"] / "plain2.mcap" if case == "inner-record" else small["mcap"]
    rec = copy_input(src, tmp_path / "rec.mcap")
    head = chunk_heads(rec)[0]
    huge = 0xFFFF_FFFF_0000
    if case == "chunk-length":
        patch(rec, head.offset + 1, "<Q", huge)
        causes = ("claims", "past the end of the data section", f"at byte {head.offset}")
    elif case == "compressed-size":
        patch(rec, head.data_offset - 8, "<Q", huge)
        causes = (f"claims {huge} compressed bytes", f"at byte {head.offset}")
    elif case == "uncompressed-size":
        strip_crcs(rec)  # the summary no longer vouches: the chunk itself is checked as it decompresses
        patch(rec, head.offset + 9 + 16, "<Q", huge)
        causes = (f"at byte {head.offset}",)
    elif case == "inner-record":
        where, _ = message_positions(rec, head)[2]
        patch(rec, where + 1, "<Q", huge)
        causes = (f"claims {huge} bytes", "past the chunk's", f"at byte {head.offset}")
    else:
        start = summary_start(rec)
        strip_crcs(rec)
        name_len = struct.unpack_from("<I", rec.read_bytes(), start + 9 + 2)[0]
        patch(rec, start + 9 + 2 + 4 + name_len, "<I", 0xFFFF_FF00)  # the encoding string's length
        causes = ()
    p = _info_under_4gb(rec)
    if case == "schema-data":  # in the summary: warned and read from the data section instead
        assert p.returncode == 0, p.stderr
        assert "MCAP summary section is damaged" in p.stderr and "MemoryError" not in p.stderr
        return
    _one_error(p, rec, "cannot read MCAP", *causes)


def test_a_ros1_record_length_beyond_the_file_is_refused_naming_the_byte_under_a_4gb_limit(tmp_path: Path) -> None:
    rec = tmp_path / "rec.bag"
    make_recording(rec, "bag", frames=5)
    data = rec.read_bytes()
    pos = 13  # after the magic: the bag header record, then the first chunk
    hlen = struct.unpack_from("<I", data, pos)[0]
    nxt = pos + 8 + hlen + struct.unpack_from("<I", data, pos + 4 + hlen)[0]
    patch(rec, nxt, "<I", 0xFFFF_FF00)
    _one_error(_info_under_4gb(rec), rec, "cannot read recording", "claims 4294967040 bytes",
               "past the end of the", f"before byte {nxt + 4}")
