"""Open ROS1 bags (and ROS2 bag folders) without ROS, with every message type registered.

``rosbags`` reads both formats. Two things its high-level ``AnyReader`` does
not survive on real UrbanNav bags, hence this thin layer:

* custom types such as ``novatel_msgs/INSPVAX`` are registered from the bag's
  own connection records (a ROS1 bag stores each type's full definition
  text), falling back to the definitions shipped in
  ``fgnlos/io/msgdefs/<package>/<Type>.msg`` (from ros-drivers/novatel_span_driver,
  BSD) when a record carries none;
* that ``INSPVAX.msg`` declares a lower-case constant (``float64 gpssec=0``),
  which ROS's own parser accepts and rosbags' grammar rejects, so opening the
  whole bag fails. Constants are never on the wire, so lines declaring a
  constant with a non-upper-case name are dropped before parsing.

:func:`open_bag` returns a :class:`Bag`; :meth:`Bag.connection` checks a
topic's presence and type and raises one-line :class:`InputError` naming the
bag and the topic.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from fgnlos.errors import InputError

log = logging.getLogger(__name__)

MSGDEF_DIR = Path(__file__).resolve().parent / "msgdefs"
# `type name=value` where the name has a lower-case letter (rosbags accepts only upper-case constant names)
_LOWER_CONST = re.compile(r"^[ \t]*[A-Za-z_][\w/]*(\[\d*\])?[ \t]+\w*[a-z]\w*[ \t]*=.*$", re.M)


def shipped_types() -> dict:
    """rosbags type dict of every ``msgdefs/<pkg>/<Type>.msg`` shipped with fgnlos."""
    from rosbags.typesys import get_types_from_msg

    typs: dict = {}
    for f in sorted(MSGDEF_DIR.glob("*/*.msg")):
        typs.update(get_types_from_msg(sanitize_msgdef(f.read_text()), f"{f.parent.name}/msg/{f.stem}"))
    return typs


def sanitize_msgdef(text: str) -> str:
    """Drop constant declarations with lower-case names (not serialised; see module docstring)."""
    return _LOWER_CONST.sub("", text)


def ros1_typestore():
    """A ROS1 (noetic) typestore with the shipped custom types added (for writing bags, e.g. in tests)."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(shipped_types())
    return ts


def _norm(msgtype: str) -> str:
    """'sensor_msgs/Imu' and 'sensor_msgs/msg/Imu' -> 'sensor_msgs/msg/Imu'."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[-1]}" if len(parts) == 2 else msgtype


@dataclass
class Bag:
    """An open bag: ``connections`` (rosbags Connection records), typed deserialisation."""

    path: Path
    reader: object
    typestore: object
    is_ros2: bool

    @property
    def connections(self) -> list:
        return list(self.reader.connections)

    def topics(self) -> dict[str, str]:
        """topic -> message type (normalised 'pkg/msg/Type')."""
        return {c.topic: _norm(c.msgtype) for c in self.connections}

    def connection(self, topic: str, msgtype: str):
        """The connections of ``topic``; InputError if it is missing or not of type ``msgtype``."""
        conns = [c for c in self.connections if c.topic == topic]
        if not conns:
            have = ", ".join(f"{t} ({m})" for t, m in sorted(self.topics().items())) or "none"
            raise InputError(self.path, f"no topic '{topic}' in the bag (topics: {have})")
        got = _norm(conns[0].msgtype)
        if got != _norm(msgtype):
            raise InputError(self.path, f"topic '{topic}' holds {got}, not {_norm(msgtype)}")
        return conns

    def messages(self, topic: str, msgtype: str) -> Iterator[tuple[int, object]]:
        """(bag record time [ns, ROS time], deserialised message) of ``topic`` in record order."""
        conns = self.connection(topic, msgtype)
        for conn, t_ns, raw in self.reader.messages(connections=conns):
            yield t_ns, self.deserialize(raw, conn.msgtype)

    def raw_messages(self, topic: str, msgtype: str):
        conns = self.connection(topic, msgtype)
        return self.reader.messages(connections=conns)

    def deserialize(self, raw, msgtype: str):
        try:
            if self.is_ros2:
                return self.typestore.deserialize_cdr(raw, _norm(msgtype))
            return self.typestore.deserialize_ros1(raw, _norm(msgtype))
        except Exception as exc:  # a truncated record or a definition that does not match the bytes
            raise InputError(self.path, f"cannot decode a {_norm(msgtype)} message: {exc}") from None

    def close(self) -> None:
        self.reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_bag(path) -> Bag:
    """Open a ROS1 ``.bag`` file or a ROS2 bag folder; InputError (one line) when it is not one."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such bag file or folder")
    if path.is_dir():
        return _open_ros2(path)
    from rosbags.rosbag1 import Reader

    reader = Reader(path)
    try:
        reader.open()
    except Exception as exc:  # rosbags' ReaderError and friends: a text file, a truncated bag, ...
        raise InputError(path, f"not a readable ROS1 bag ({exc})") from None
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    typs = shipped_types()
    for c in reader.connections:
        text = getattr(c.msgdef, "data", "") or ""
        if not text.strip():
            continue
        try:
            typs.update(get_types_from_msg(sanitize_msgdef(text), _norm(c.msgtype)))
        except Exception as exc:  # keep the shipped/standard definition, say so
            log.warning("%s: cannot parse the bag's definition of %s (%s); using the built-in one", path, c.msgtype, exc)
    try:
        ts.register(typs)
    except Exception as exc:
        reader.close()
        raise InputError(path, f"conflicting message definitions in the bag: {exc}") from None
    log.debug("%s: %d connections, types registered from the bag: %s", path, len(reader.connections),
              ", ".join(sorted({_norm(c.msgtype) for c in reader.connections})))
    return Bag(path, reader, ts, is_ros2=False)


def _open_ros2(path: Path) -> Bag:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    default = get_typestore(Stores.ROS2_HUMBLE)
    default.register(shipped_types())
    reader = AnyReader([path], default_typestore=default)
    try:
        reader.open()
    except Exception as exc:
        raise InputError(path, f"not a readable ROS2 bag folder ({exc})") from None
    return Bag(path, _AnyAdapter(reader), reader.typestore, is_ros2=True)


class _AnyAdapter:
    """AnyReader behind the same connections/messages/close surface as rosbag1.Reader."""

    def __init__(self, reader):
        self._r = reader

    @property
    def connections(self):
        return self._r.connections

    def messages(self, connections):
        return self._r.messages(connections=connections)

    def close(self):
        self._r.close()
