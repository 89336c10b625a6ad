"""Recovering a bag whose recorder was killed (SIGKILL): the MCAP file is read up to its
tear with the ``mcap`` library's StreamReader and written again as a closed bag; also from
the shell: ``python -m arm_bag recover BAG_DIR`` (``info BAG_DIR``: its topics and counts)."""
from __future__ import annotations

import argparse
import os
import shutil
import struct
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from arm_bag.read import read_bag
from arm_bag.types import BagError, typestore


@dataclass(frozen=True)
class Recovery:
    """What ``recover_bag`` did: messages kept per topic, bytes discarded at the end of the
    file, where the truncated original was kept, and why the scan stopped ("torn record",
    "end of file", "data end", "malformed record at byte ...")."""

    path: Path
    recovered: bool
    counts: dict[str, int]
    discarded_bytes: int
    original: Path | None
    stop: str


def _scan(source: Path, take) -> tuple[int, str]:
    """Call ``take`` with every Schema, Channel and Message record of the MCAP file ``source``,
    from the start up to the first record that is torn or does not parse; return (the byte
    offset where the last complete record ends, why the scan stopped).

    The records are read with the ``mcap`` library's StreamReader, which reads each chunk
    whole (decompressing it and checking its CRC) before it yields any of its records, so a
    chunk counts all or nothing.
    """
    import zstandard
    from mcap.exceptions import EndOfFile, InvalidMagic, McapError, RecordLengthLimitExceeded
    from mcap.records import Channel, DataEnd, Footer, Message, Schema
    from mcap.stream_reader import MAGIC_SIZE, StreamReader

    size = source.stat().st_size
    if size < MAGIC_SIZE:
        raise BagError(f"{source}: the file is empty: nothing was flushed before the recorder "
                       f"stopped")
    with open(source, "rb") as stream:
        # A record said to be longer than the whole file is torn (or its length is): refused
        # before it is read, instead of at the library's default of 4 GiB.
        records = StreamReader(stream, validate_crcs=True, record_size_limit=size).records
        good = MAGIC_SIZE
        while True:
            try:
                record = next(records)
            except StopIteration:  # after a footer: a closed file
                return good, "end of file"
            except InvalidMagic:
                raise BagError(f"{source}: not an MCAP file (bad magic)") from None
            except (EndOfFile, struct.error, RecordLengthLimitExceeded) as exc:
                # mcap 1.6 raises EndOfFile where a read finds no byte left and struct.error
                # where it finds too few: the reader ran into the end of the file, unless this
                # happened inside a chunk it had read whole (then that chunk is malformed)
                if good == size:
                    return good, "end of file"
                if isinstance(exc, RecordLengthLimitExceeded) or stream.tell() == size:
                    return good, "torn record"
                return good, f"malformed record at byte {good}: {str(exc) or type(exc).__name__}"
            except (McapError, ValueError, RuntimeError, zstandard.ZstdError) as exc:
                # a chunk's CRC mismatch, a string that is not UTF-8, a chunk that does not
                # decompress (lz4 raises RuntimeError): whole there, but corrupt
                return good, f"malformed record at byte {good}: {exc}"
            if isinstance(record, (DataEnd, Footer)):
                return stream.tell(), "data end"
            if isinstance(record, (Schema, Channel, Message)):
                take(record)
            good = stream.tell()


def recover_bag(path: str | Path, keep_original: bool = True) -> Recovery:
    """Rebuild a readable bag from the MCAP file of a recorder that was killed.

    The recorder closes its MCAP chunk and flushes the file every ``flush_period``; on SIGKILL
    the file ends after the last flushed chunk (possibly in a torn record) and has no summary,
    footer or metadata.yaml. This reads the file's records from the start with the ``mcap``
    library's stream reader (chunks compressed or not, their CRCs checked), keeps every complete
    chunk (schemas, channels, messages), drops the torn tail, and writes a new bag with the same
    topics, types and QoS in the same directory with ``rosbags``; the truncated file is kept as
    ``<name>.mcap.truncated`` unless keep_original is False. A bag that was closed is left as is
    (``recovered`` False). Raises BagError naming the bag when there is nothing to recover from.
    """
    from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer

    path = Path(path)
    if path.suffix == ".mcap" and path.is_file():
        path = path.parent
    files = sorted(path.glob("*.mcap")) if path.is_dir() else []
    if not files:
        raise BagError(f"{path}: no .mcap file to recover")
    if len(files) > 1:
        raise BagError(f"{path}: {len(files)} .mcap files; recovery handles one")
    source = files[0]
    if (path / "metadata.yaml").is_file():
        try:
            with Reader(path) as reader:
                counts = {c.topic: c.msgcount for c in reader.connections}
            return Recovery(path, False, counts, 0, None, "closed bag")
        except ReaderError:
            pass  # metadata present but storage torn: rebuild below
    from mcap.records import Channel, Message, Schema
    from rosbags.rosbag2.metadata import parse_qos

    size = source.stat().st_size
    store = typestore()
    schemas: dict[int, str] = {}  # schema id -> message type
    connections: dict = {}        # channel id -> the rebuilt bag's connection
    counts: dict[str, int] = {}

    def take(record) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record.name
        elif isinstance(record, Channel) and record.id not in connections:
            msgtype = schemas.get(record.schema_id)
            if msgtype not in store.types:
                raise BagError(f"{source}: topic {record.topic}: type {msgtype} is not a ROS 2 "
                               f"Jazzy type known to rosbags; cannot rebuild it")
            qos = record.metadata.get("offered_qos_profiles")
            connections[record.id] = writer.add_connection(
                record.topic, msgtype, typestore=store,
                serialization_format=record.message_encoding,
                offered_qos_profiles=parse_qos(qos) if qos else [])
            counts[record.topic] = 0
        elif isinstance(record, Message) and record.channel_id in connections:
            connection = connections[record.channel_id]
            writer.write(connection, record.log_time, record.data)
            counts[connection.topic] += 1

    temp = Path(tempfile.mkdtemp(prefix=f".{path.name}.recover-", dir=path.parent))
    try:
        rebuilt = temp / path.name
        with Writer(rebuilt, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            good, reason = _scan(source, take)
        target = path / f"{path.name}.mcap"
        original = None
        if keep_original:
            original = source.with_name(source.name + ".truncated")
            os.replace(source, original)
        elif source != target:
            source.unlink()
        os.replace(rebuilt / f"{path.name}.mcap", target)
        os.replace(rebuilt / "metadata.yaml", path / "metadata.yaml")
    finally:
        shutil.rmtree(temp, ignore_errors=True)
    return Recovery(path, True, counts, size - good, original, reason)



def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m arm_bag",
                                     description="Inspect or recover a suite bag.")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="topics, types and message counts").add_argument("bag")
    rec = sub.add_parser("recover", help="rebuild a bag whose recorder was killed")
    rec.add_argument("bag")
    args = parser.parse_args(argv)
    try:
        if args.command == "recover":
            result = recover_bag(args.bag)
            if not result.recovered:
                print(f"{result.path}: already a closed bag, nothing to do")
            else:
                print(f"{result.path}: recovered {sum(result.counts.values())} messages, "
                      f"discarded the last {result.discarded_bytes} bytes ({result.stop}); "
                      f"the truncated file is kept as {result.original.name}")
            counts = result.counts
        else:
            bag = read_bag(args.bag)
            counts = bag.counts
            for topic in sorted(counts):
                print(f"{topic}  {bag.types[topic]}  {counts[topic]}")
            return 0
        for topic in sorted(counts):
            print(f"  {topic}: {counts[topic]}")
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
