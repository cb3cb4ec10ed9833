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

from pathlib import Path

from mcap.writer import CompressionType, Writer
from network import run_files

MCAP_FILE = run_files.RECORDING
LIBRARY = "axebot-emulator"
PROFILE = ""          # no ROS profile: the well-known Foxglove schemas are protobuf and JSON Schema


def write_mcap(run_dir: Path, output: Path | None = None) -> Path | None:
    """Write ``run_dir/run.mcap`` (or ``output``); None when the run has no
    ``scenario.json`` (nothing ran there)."""
    run_dir = Path(run_dir)
    if not (run_dir / run_files.SCENARIO).exists():
        return None
    from axebot.foxglove_stream import RunStream
    stream = RunStream(run_dir)
    messages = stream.poll(final=True)
    output = Path(output) if output is not None else run_dir / MCAP_FILE
    partial = output.with_name(output.name + ".partial")
    with open(partial, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=LIBRARY)
        schema_ids: dict[tuple[str, str, bytes], int] = {}
        channel_ids: dict[str, int] = {}
        sequence: dict[str, int] = {}
        for msg in messages:
            if msg.topic not in channel_ids:
                ch = stream.channels[msg.topic]
                key = (ch.schema_name, ch.schema_encoding, ch.schema_data)
                if key not in schema_ids:
                    schema_ids[key] = writer.register_schema(ch.schema_name, ch.schema_encoding, ch.schema_data)
                channel_ids[msg.topic] = writer.register_channel(msg.topic, ch.message_encoding, schema_ids[key])
            sequence[msg.topic] = sequence.get(msg.topic, 0) + 1
            writer.add_message(channel_ids[msg.topic], log_time=msg.t_ns, data=msg.data, publish_time=msg.t_ns,
                               sequence=sequence[msg.topic])
        writer.finish()
    # a reader never sees half a file: the name appears only once the file is whole
    partial.replace(output)
    return output
