"""Writing a ROS 2 bag as MCAP (CDR messages, ros2msg schemas) without rosbag2.

``ros2 bag info run.mcap`` and Foxglove read the result. Messages arrive already serialized
(raw subscriptions), so recording costs no deserialization. Chunks are small and the file is
flushed after each, so a run that ends abruptly keeps everything up to its last chunk. A schema
is the .msg text of its type and of every type it names, each found through the ament index and
read by rosidl's own .msg parser (rosidl_adapter), as rosbag2 writes it.
"""

from __future__ import annotations

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from mcap.writer import CompressionType, IndexType, Writer
from rosidl_adapter.parser import parse_message_string

_SEP = "=" * 80


def _msg_file(type_name: str) -> Path:
    pkg, _, name = type_name.partition("/msg/") if "/msg/" in type_name else type_name.partition("/")
    return Path(get_package_share_directory(pkg)) / "msg" / f"{name}.msg"


def _dependencies(text: str, type_name: str) -> list[str]:
    """The message types the fields of ``type_name`` (its .msg ``text``) name, in field order, as
    rosidl's own parser reads them (``Header`` is std_msgs', a bare type the package's own)."""
    pkg, _, name = type_name.partition("/msg/")
    spec = parse_message_string(pkg, name, text)
    return [f"{f.type.pkg_name}/msg/{f.type.type}" for f in spec.fields if not f.type.is_primitive_type()]


def message_definition(type_name: str) -> str:
    """The full ros2msg definition of ``pkg/msg/Type``: its .msg text, then every dependency."""
    main = _msg_file(type_name).read_text()
    out = [main.rstrip("\n")]
    seen = {type_name}
    queue = _dependencies(main, type_name)
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_file(dep).read_text()
        out.append(f"{_SEP}\nMSG: {dep.replace('/msg/', '/')}\n{text.rstrip(chr(10))}")
        queue.extend(_dependencies(text, dep))
    return "\n".join(out) + "\n"


class BagWriter:
    """An MCAP file of ROS 2 messages; channels and schemas registered on first use."""

    def __init__(self, path: Path, chunk_size: int = 64 * 1024):
        self.path = Path(path)
        self._fh = self.path.open("wb")
        # No message indexes (optional in MCAP: readers find messages through the chunk indexes):
        # the writer keeps every chunk's index until the end, and with one offset per channel in it
        # a chunk's index cost 3 KB, 0.45 MB a minute at 5 v 5 (scripts/bench soak); without them, 0.2 KB.
        self._writer = Writer(
            self._fh,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL & ~IndexType.MESSAGE,
        )
        self._writer.start(profile="ros2", library="herding_sim")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.count = 0
        self.closed = False

    def channel(self, topic: str, type_name: str) -> int:
        if topic not in self._channels:
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    name=type_name, encoding="ros2msg", data=message_definition(type_name).encode()
                )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name]
            )
            self._seq[topic] = 0
        return self._channels[topic]

    def write(self, topic: str, type_name: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        if self.closed:
            return
        cid = self.channel(topic, type_name)
        self._seq[topic] += 1
        self._writer.add_message(
            channel_id=cid, log_time=log_time_ns, data=data, publish_time=publish_time_ns, sequence=self._seq[topic]
        )
        self.count += 1
        self._fh.flush()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._writer.finish()
            self._fh.close()


MCAP_MAGIC = b"\x89MCAP0\r\n"


def bag_is_complete(path: Path) -> bool:
    """The file ends with the MCAP footer magic: it was closed (a SIGKILLed recorder's is not)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            fh.seek(0, 2)
            if fh.tell() < 2 * len(MCAP_MAGIC):
                return False
            fh.seek(-len(MCAP_MAGIC), 2)
            return fh.read() == MCAP_MAGIC
    except OSError:
        return False


def recover_bag(path: Path) -> dict:
    """Rewrite an unclosed MCAP (its recorder was killed) into one that any MCAP reader opens.

    Every complete record is kept: schemas, channels and messages are read in order until the
    file ends mid-record; they are written to a new file, which takes ``path``'s place; the
    original is kept beside it as ``<name>.unclosed``. Returns what was recovered.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    path = Path(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    ended = "end of file"
    with path.open("rb") as fh:
        try:
            for rec in StreamReader(fh, emit_chunks=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    messages.append(rec)
        except (McapError, EOFError, ValueError, OSError) as e:  # the file ends mid-record
            ended = f"{type(e).__name__} after the last complete record"
    kept = path.with_name(path.name + ".unclosed")
    tmp = path.with_name(path.name + ".recovering")
    with tmp.open("wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="herding_sim (recovered)")
        schema_id = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in schemas.items()}
        channel_id = {
            cid: w.register_channel(c.topic, c.message_encoding, schema_id.get(c.schema_id, 0), c.metadata)
            for cid, c in channels.items()
        }
        written = 0
        for m in messages:
            if m.channel_id in channel_id:
                w.add_message(channel_id[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
                written += 1
        w.finish()
    path.replace(kept)
    tmp.replace(path)
    return {"messages": written, "channels": len(channel_id), "original": kept.name, "read_until": ended}
