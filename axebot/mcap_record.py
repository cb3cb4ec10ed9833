"""``runs/<id>/run.mcap``: the whole run for Foxglove or Lichtblick, written once it has ended.

It is made from the run's own files (``axebot/foxglove_stream.py``), after every process
has closed them, so it needs no process of its own and comes out the same whatever ran
the network (``axebot up``, ``--inline``, ``replay``, the Python API). Two runs of one
scenario and seed have byte-identical files, and so byte-identical MCAPs: the writer's
library string is fixed (not the mcap package's version), nothing in the file comes
from the wall clock, the messages are in virtual-time order with channels and schemas
numbered in the order they first appear, and zstd compresses the same bytes the same way.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Callable, Iterable

from mcap.records import MessageIndex
from mcap.writer import CompressionType, Writer
from mcap.opcode import Opcode
from network import run_files

MCAP_FILE = run_files.RECORDING
LIBRARY = "axebot-emulator"
PROFILE = ""          # no ROS profile: the well-known Foxglove schemas are protobuf and JSON Schema
MESSAGE_HEAD = struct.Struct("<BQHIQQ")     # opcode, record length, channel, sequence, log and publish time
MESSAGE_FIELDS = MESSAGE_HEAD.size - 9      # what a Message record holds before its data


def write_mcap(run_dir: Path, output: Path | None = None) -> Path | None:
    """Write ``run_dir/run.mcap`` (or ``output``); None when the run has no
    ``scenario.json`` (nothing ran there). The messages stream from the run's files
    to the file: its memory does not grow with the run's length."""
    run_dir = Path(run_dir)
    if not (run_dir / run_files.SCENARIO).exists():
        return None
    from axebot.foxglove_stream import OutOfOrder, RunStream
    output = Path(output) if output is not None else run_dir / MCAP_FILE
    partial = output.with_name(output.name + ".partial")
    stream = RunStream(run_dir)
    try:
        _write(partial, stream, stream.stream())
    except OutOfOrder:
        # a file not in time order (written by hand, say): all of it in memory, sorted
        stream = RunStream(run_dir)
        _write(partial, stream, stream.poll(final=True))
    # a reader never sees half a file: the name appears only once the file is whole
    partial.replace(output)
    return output


def _write(path: Path, stream, messages: Iterable) -> None:
    with open(path, "wb") as out:
        recorder = _Recorder(out)
        schema_ids: dict[tuple[str, str, bytes], int] = {}

        def register(topic: str) -> int:
            ch = stream.channels[topic]
            key = (ch.schema_name, ch.schema_encoding, ch.schema_data)
            if key not in schema_ids:
                schema_ids[key] = recorder.writer.register_schema(ch.schema_name, ch.schema_encoding, ch.schema_data)
            return recorder.writer.register_channel(topic, ch.message_encoding, schema_ids[key])
        recorder.add_all(messages, register)
        recorder.finish()


class _MessageIndex(MessageIndex):
    """A chunk's index of one channel, its ``(time, offset)`` pairs kept flat and written at once."""

    def write(self, stream) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 8)
        stream.write(struct.pack(f"<{len(self.records)}Q", *self.records))
        stream.finish_record()


class _Recorder:
    """The mcap package's Writer for the file's structure (header, schemas, channels, chunks,
    indexes, summary), with each message written straight into the chunk it is building:
    the bytes of ``Writer.add_message(channel, log_time=t, publish_time=t, sequence=n)``
    for messages in time order, without its per-message Python (a record object, three
    writes and a seek per message). ``tests/test_mcap_record.py`` holds the two to the same bytes."""

    def __init__(self, out) -> None:
        self.writer = Writer(out, compression=CompressionType.ZSTD)
        self.writer.start(profile=PROFILE, library=LIBRARY)
        self._chunk = self.writer._Writer__chunk_builder
        self._chunk_size = self.writer._Writer__chunk_size
        self._finalize_chunk = self.writer._Writer__finalize_chunk
        self._statistics = self.writer._Writer__statistics
        self._sequence: dict[int, int] = {}
        self._channels: dict[str, int] = {}
        self._first_ns: int | None = None
        self._last_ns = 0

    def add_all(self, messages: Iterable, register: Callable[[str], int]) -> None:
        """Every message ``(t_ns, topic, data)``, in time order; ``register(topic)`` gives a
        new topic its channel (its records go into the open chunk, which may close it).

        The open chunk's count, times and write position are followed in local names and
        handed to the chunk before anything of the mcap package's reads them."""
        chunk, chunk_size, finalize, head = self._chunk, self._chunk_size, self._finalize_chunk, MESSAGE_HEAD.pack
        sequence, indices, channels = self._sequence, self._chunk.message_indices, self._channels
        opcode = Opcode.MESSAGE
        buffer = chunk.record_writer._buffer
        position, count, start_ns = buffer.tell(), chunk.num_messages, chunk.message_start_time
        last_ns = self._last_ns
        for t_ns, topic, data in messages:
            channel = channels.get(topic)
            if channel is None:
                chunk.num_messages, chunk.message_start_time, chunk.message_end_time = count, start_ns, last_ns
                channel = channels[topic] = register(topic)
                buffer = chunk.record_writer._buffer
                position, count, start_ns = buffer.tell(), chunk.num_messages, chunk.message_start_time
                if self._first_ns is None:
                    self._first_ns = t_ns
            if count == 0:
                start_ns = t_ns
            number = sequence[channel] = sequence.get(channel, 0) + 1
            index = indices.get(channel)
            if index is None:
                index = indices[channel] = _MessageIndex(channel_id=channel, records=[])
            index.records += (t_ns, position)
            count += 1
            buffer.write(head(opcode, MESSAGE_FIELDS + len(data), channel, number, t_ns, t_ns))
            buffer.write(data)
            position += MESSAGE_HEAD.size + len(data)
            last_ns = t_ns
            if position > chunk_size:
                chunk.num_messages, chunk.message_start_time, chunk.message_end_time = count, start_ns, t_ns
                finalize()
                buffer = chunk.record_writer._buffer
                position, count = buffer.tell(), 0
        self._last_ns = last_ns
        chunk.num_messages, chunk.message_start_time = count, start_ns
        if count:
            chunk.message_end_time = last_ns

    def finish(self) -> None:
        stats = self._statistics
        stats.message_count = sum(self._sequence.values())
        stats.channel_message_counts.update(self._sequence)
        if self._first_ns is not None:
            stats.message_start_time, stats.message_end_time = self._first_ns, self._last_ns
        self.writer.finish()
