"""Recording ROS 2 messages into an MCAP file (profile ``ros2``, encoding ``cdr``).

The files open in Foxglove, PlotJuggler and ``ros2 bag`` like those of ``ros2 bag record
-s mcap``: each message is rclpy's CDR serialization, and each schema is the full
``ros2msg`` definition of its type in the concatenated form rosbag2 writes — the type's
``.msg`` text, then for every nested non-builtin type (depth first, each once) a line of 80
``=``, ``MSG: pkg/Name`` and that type's ``.msg`` text. The ``.msg`` texts come from the
installed share directories of the interface packages.

    with McapRecorder('cell.mcap') as recorder:
        recorder.write('/schedule', schedule_msg, log_time_ns=stamp_ns)
"""
from __future__ import annotations

import functools
import re
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer
from rclpy.serialization import serialize_message

# Field types of a .msg file that are not messages (rosidl's primitive types).
PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))
SEPARATOR = '=' * 80
# A generated service or action class is one part of its .srv / .action file: the parts are
# separated by lines of '---'.
_PART_INDEX = {'srv': {'Request': 0, 'Response': 1},
               'action': {'Goal': 0, 'Result': 1, 'Feedback': 2}}
# The type of a field: the first word, without array or string bounds ("string<=5[<=3]").
_FIELD_TYPE = re.compile(r'^\s*([A-Za-z_][\w/]*)')


def message_type_name(msg) -> str:
    """The full type name of a message instance, e.g. ``'trajectory_msgs/msg/JointTrajectory'``.

    Raises:
        ValueError: if ``msg`` is not an instance of a generated ROS 2 message class.
    """
    cls = type(msg)
    parts = cls.__module__.split('.')
    if (len(parts) < 3 or parts[1] not in ('msg', 'srv', 'action')
            or not callable(getattr(cls, 'get_fields_and_field_types', None))):
        raise ValueError(f'msg must be a ROS 2 message, got {cls.__module__}.{cls.__name__}')
    return f'{parts[0]}/{parts[1]}/{cls.__name__}'


def _split_name(type_name: str) -> tuple[str, str, str]:
    """``'pkg/msg/Name'`` or ``'pkg/Name'`` → (pkg, interface kind, Name)."""
    parts = type_name.split('/')
    if len(parts) == 2:
        return parts[0], 'msg', parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise ValueError(f'not a ROS 2 type name: {type_name!r}')


@functools.lru_cache(maxsize=None)
def _definition_text(type_name: str) -> str:
    """The text of one type's own definition, from its package's share directory."""
    package, kind, name = _split_name(type_name)
    try:
        share = Path(get_package_share_directory(package))
    except PackageNotFoundError:
        raise ValueError(f'no installed package {package!r} for the type {type_name}') from None
    if kind == 'msg':
        path = share / 'msg' / f'{name}.msg'
        part = None
    else:
        base, _, suffix = name.rpartition('_')
        part = _PART_INDEX.get(kind, {}).get(suffix)
        if part is None:
            raise ValueError(f'no message definition file for the type {type_name}')
        path = share / kind / f'{base}.{kind}'
    if not path.is_file():
        raise ValueError(f'no message definition file for the type {type_name}: {path}')
    text = path.read_text(encoding='utf-8')
    if part is not None:
        text = re.split(r'^---\s*$', text, flags=re.MULTILINE)[part]
    return text.strip('\n')


def _nested_types(package: str, text: str) -> list[str]:
    """The message types of the fields of a definition, in field order, as ``pkg/Name``.

    A type without a package is of the definition's own package (rosidl's rule).
    """
    found = []
    for line in text.splitlines():
        line = line.split('#', 1)[0]
        match = _FIELD_TYPE.match(line)
        if match is None or len(line.split()) < 2:
            continue
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        pkg, _, name = _split_name(field_type if '/' in field_type else f'{package}/{field_type}')
        if f'{pkg}/{name}' not in found:
            found.append(f'{pkg}/{name}')
    return found


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` definition of a type, as rosbag2 stores it in MCAP schemas.

    Args:
        type_name: ``'pkg/msg/Name'`` (or ``'pkg/Name'``; service and action parts such as
            ``'pkg/action/Name_Feedback'`` are read from their .srv / .action files).

    Returns:
        The type's definition text, followed for each nested non-builtin type (recursively,
        depth first, each once) by a line of 80 ``=``, ``MSG: pkg/Name`` and its text.

    Raises:
        ValueError: if the package or a definition file is not installed.
    """
    root_package = _split_name(type_name)[0]
    root_text = _definition_text(type_name)
    sections = [root_text]
    seen = set()

    def append_nested(package: str, text: str) -> None:
        for nested in _nested_types(package, text):
            if nested in seen:
                continue
            seen.add(nested)
            nested_text = _definition_text(nested)
            sections.append(f'{SEPARATOR}\nMSG: {nested}\n{nested_text}')
            append_nested(nested.split('/')[0], nested_text)

    append_nested(root_package, root_text)
    return '\n'.join(sections) + '\n'


class McapRecorder:
    """Writes ROS 2 messages into an MCAP file that ``ros2 bag``, Foxglove and PlotJuggler
    read.

    One schema is registered per message type and one channel per topic, on the first
    message of each; a topic keeps the type of its first message.

    Args:
        path: Output file (created or overwritten).
        compression: Chunk compression, ``'zstd'`` (as ``ros2 bag record``), ``'lz4'`` or
            ``'none'``.
    """

    def __init__(self, path: str | Path, *, compression: str = 'zstd'):
        compressions = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                        'none': CompressionType.NONE}
        if compression not in compressions:
            raise ValueError(f'compression must be one of {sorted(compressions)}, '
                             f'got {compression!r}')
        self.path = Path(path)
        self._stream = open(self.path, 'wb')
        self._writer = Writer(self._stream, compression=compressions[compression])
        self._writer.start(profile=Profile.ROS2, library='energy_planner')
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}   # topic → (channel id, type name)
        self._sequences: dict[str, int] = {}
        self._closed = False

    def write(self, topic: str, msg, log_time_ns: int, *,
              publish_time_ns: int | None = None) -> None:
        """Append one message.

        Args:
            topic: Topic name, e.g. ``'/schedule'``.
            msg: Any generated ROS 2 message instance.
            log_time_ns: Time of the record [ns] (e.g. the cell clock's stamp), ≥ 0.
            publish_time_ns: Publication time [ns]; ``log_time_ns`` when None.

        Raises:
            ValueError: for an empty topic, a negative time, a message that is not a ROS 2
                message, one of another type than the topic's first, or a type whose
                definition is not installed.
            RuntimeError: after ``close()``.
        """
        if self._closed:
            raise RuntimeError(f'the recorder of {self.path} is closed')
        if not isinstance(topic, str) or not topic:
            raise ValueError(f'topic must be a non-empty string, got {topic!r}')
        publish_time_ns = log_time_ns if publish_time_ns is None else publish_time_ns
        for name, value in (('log_time_ns', log_time_ns), ('publish_time_ns', publish_time_ns)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f'{name} must be an int ≥ 0, got {value!r}')
        type_name = message_type_name(msg)
        channel = self._channels.get(topic)
        if channel is None:
            channel = (self._writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.CDR,
                schema_id=self._schema_id(type_name)), type_name)
            self._channels[topic] = channel
            self._sequences[topic] = 0
        elif channel[1] != type_name:
            raise ValueError(f'topic {topic} carries {channel[1]}, got a {type_name}')
        self._writer.add_message(channel_id=channel[0], log_time=log_time_ns,
                                 publish_time=publish_time_ns, sequence=self._sequences[topic],
                                 data=serialize_message(msg))
        self._sequences[topic] += 1

    def _schema_id(self, type_name: str) -> int:
        if type_name not in self._schema_ids:
            definition = message_definition(type_name)
            self._schema_ids[type_name] = self._writer.register_schema(
                name=type_name, encoding=SchemaEncoding.ROS2, data=definition.encode())
        return self._schema_ids[type_name]

    def close(self) -> None:
        """Write the summary and close the file; later calls do nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._stream.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
