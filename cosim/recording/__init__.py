"""MCAP recording of simulation runs: a generic writer (`RunRecorder`) and reader (`read_run`).

    from cosim.recording import Channel, RunRecorder, read_run, read_metadata

The package: `channel` (topics, field kinds, schemas), `writer` (`RunRecorder`), `reader`
(`read_run`, `read_metadata`), `chunk_reader` (the chunks' messages, with numpy),
`json_encoding` and `ros1_encoding` (the two message encodings), `provenance` (package
versions, git commit, host), `chunks` (the MCAP chunk writer underneath).

A closed-loop run produces, at every communication step k (t_k = k·h), a few named vector
signals. Each group of signals that is sampled together is a `Channel`; one run is one MCAP
file that Foxglove can open and plot, and that `read_run` turns into one DataFrame per topic.

File layout (``results/runs/.../run.mcap``)
-------------------------------------------
- Header: profile ``""``, library ``"fxsmc.recorder/1 mcap-python/<version>"``.
- Metadata record ``"fxsmc.run"`` (`RUN_RECORD`): everything that must be equal for two
  identical runs (scenario, package versions, git commit). MCAP metadata is str → str:
  a nested dict is stored as compact JSON text with sorted keys, so a value beginning with
  ``"{"`` always means JSON; plain strings that begin with ``"{"`` are refused.
- Metadata record ``"fxsmc.host"`` (`HOST_RECORD`): what may differ between identical runs
  (wall-clock time, host name, Python version, platform), see `host_info`.
- One schema and one channel per `Channel`: schema encoding ``"jsonschema"``, message
  encoding ``"json"`` (with ``encoding="ros1"``, `cosim.loop.write_run`'s default:
  ``"ros1msg"`` and ``"ros1"``, `cosim.recording.ros1_encoding`). Channel metadata:
  ``description``, ``units`` (JSON text, may be absent) and ``nonfinite`` (the writer's
  policy, below).
- Messages: one per channel per `RunRecorder.write`, a compact JSON object
  ``{"t":0.001,"q":[...],"status":0}`` with keys in the channel's field order. ``t`` is the
  simulation time in seconds; log_time = publish_time = round(t·1e9) ns (so t = 0 is the
  Unix epoch on Foxglove's timeline); sequence is the channel's message counter from 0.
  Times increase strictly per channel.
- Chunks: zstd (level 1), 1 MiB uncompressed by default, with message indexes (Foxglove's indexed
  reader needs them; `read_run` does not: `cosim.recording.chunk_reader` decodes whole
  chunks with numpy). The data section CRC,
  the chunk CRCs and the summary CRC are all written; with the magic and record framing
  checked too, the reader detects damage to any byte of the file.
- Summary: schemas, channels, statistics (message counts per channel), chunk and metadata
  indexes, summary offsets. A file without a footer or summary (a crash, a truncated copy)
  is never a valid recording.

Field kinds: a vector of n float64 (n ≥ 1, JSON array of exactly n numbers), `SCALAR` (one
float64, a plain JSON number) or `INTEGER` (a plain JSON integer, e.g. a status code; note
that Foxglove types JSON-schema integers as uint32 for its message-path hints).

Units: ``t`` in s, MCAP times in ns; fields carry the units given in `Channel.units`.

Column names on reading follow FMI structured names, 1-based: ``q[1]``, ``q[2]``, ...;
Foxglove's message paths are 0-based: ``/joint_state.q[0]`` is column ``q[1]``.

Floats round-trip bit-exactly (JSON written with Python's shortest repr). JSON has no NaN or
Inf: by default a non-finite value is refused with a ValueError naming topic and field (and
the recorder stays usable, so a diverged run can stop and still `close()`); with
``nonfinite="null"`` such values are written as JSON ``null`` and read back as NaN. The
schema keeps ``"type": "number"`` even then, because Foxglove rejects type lists such as
``["number", "null"]``; the channel's ``nonfinite`` metadata says that null may occur.

Robot channels (Foxglove's types; `cosim.recording.robot`): the URDF as attachment
``robot.urdf`` and on ``/robot_description`` (``std_msgs/String``), the link frames on ``/tf``
(``foxglove.FrameTransforms``, 50 Hz), the reference path and the tool's trail on
``/scene/reference`` and ``/scene/trail`` (``foxglove.SceneUpdate``), in the recording's
encoding. `read_run` skips them; `cosim.recording.robot.read_frames` reads the frames.
Recordings without them (older files) read as before.

Failure behaviour: the writer writes to ``.<name>.tmp-<random>`` in the target directory and
renames it to ``path`` only when `RunRecorder.close` (or a ``with`` block without exception)
has finished the file and fsync'ed it. On an exception, on `RunRecorder.abort` and at
interpreter exit for a recorder never closed, the temporary file is deleted; a file already
at ``path`` is untouched. Only a killed process can leave a ``.tmp-`` file behind, and that
is neither named like a recording nor readable as one (it has no footer).
"""

from cosim.recording.channel import (
    ENCODINGS,
    HOST_RECORD,
    INTEGER,
    RUN_RECORD,
    SCALAR,
    Channel,
    EncodedChannel,
    RecordingError,
)
from cosim.recording.provenance import git_commit, host_info, package_versions
from cosim.recording.reader import read_metadata, read_run
from cosim.recording.writer import RunRecorder

__all__ = [
    "ENCODINGS",
    "HOST_RECORD",
    "INTEGER",
    "RUN_RECORD",
    "SCALAR",
    "Channel",
    "EncodedChannel",
    "RecordingError",
    "RunRecorder",
    "git_commit",
    "host_info",
    "package_versions",
    "read_metadata",
    "read_run",
]
