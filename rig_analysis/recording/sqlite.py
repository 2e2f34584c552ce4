"""rosbag2's sqlite3 storage (``.db3``), read with the standard library's sqlite3.

The two tables spinrig needs have kept their columns through every rosbag2 schema version (1 to
4): ``topics`` (id, name, type) and ``messages`` (topic_id, timestamp, data). One query reads the
messages straight into raw bytes, in timestamp order; rosbags' reader would do the same through
apsw and its own message objects, for no gain here (``bench/bench_inputs.py`` times this reader).
The file is opened read-only. A file sqlite cannot read, or one without those tables, is a
RecordingError; a query that fails part-way (a damaged page) keeps the messages read before it
(``complete`` False), as the MCAP reader does.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterable
from pathlib import Path

from rig_analysis.recording.records import RawMessage, Recording, RecordingError

TABLES = ("topics", "messages")


def read_db3(path: str | Path, topics: Iterable[str] | None = None, name: Path | None = None) -> Recording:
    """Read a rosbag2 sqlite3 storage file (only ``topics`` if given); ``name`` is the path shown
    in messages (default ``path``)."""
    path = Path(path)
    shown = name or path
    if not path.is_file():
        raise RecordingError(f"cannot open {shown}: No such file")
    recording = Recording(shown, container="sqlite3")
    try:
        connection = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise RecordingError(f"cannot open {shown}: {exc}") from None
    try:
        try:
            found = {row[0] for row in connection.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if not set(TABLES) <= found:
                raise RecordingError(f"{shown} is not a rosbag2 sqlite3 file "
                                     f"(tables: {', '.join(sorted(found)) or 'none'})")
            rows = connection.execute("SELECT id, name, type FROM topics ORDER BY id").fetchall()
        except sqlite3.DatabaseError as exc:
            raise RecordingError(f"{shown} is not a readable rosbag2 sqlite3 file ({exc})") from None
        names = {topic_id: name for topic_id, name, _ in rows}
        recording.topic_types.update((name, type_name) for _, name, type_name in rows)
        wanted = set(topics) if topics is not None else None
        ids = [i for i, topic in names.items() if wanted is None or topic in wanted]
        query = (f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({','.join('?' * len(ids))}) "
                 "ORDER BY timestamp, id")
        lists = {i: recording.messages.setdefault(names[i], []) for i in ids}
        try:
            for topic_id, stamp, data in connection.execute(query, ids):
                lists[topic_id].append(RawMessage(names[topic_id], stamp, stamp, data))
        except sqlite3.DatabaseError as exc:
            recording.complete = False
            recording.problem = f"sqlite3: {exc}"
        for topic in [t for t, messages in recording.messages.items() if not messages]:
            del recording.messages[topic]
    finally:
        connection.close()
    return recording
