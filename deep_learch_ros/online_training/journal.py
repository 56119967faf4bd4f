"""
An append-only journal of the learner's input: every scene and demonstration as it arrives.

The learner writes each accepted scene and each demonstration (serialized CDR bytes)
here before it keeps it, so a learner killed at any moment (SIGKILL included) finds all
of its input again when it restarts; the checkpoint holds only the network.

File layout: the 8-byte magic ``MAGIC``, then records of
``kind (uint8) | length (uint32 LE) | crc32 of payload (uint32 LE) | payload``.
Every write goes to the OS at once (unbuffered), so a killed process loses nothing it
had written; a record cut short by the kill (a torn tail) is recognised and left out on
reading, and a record whose checksum does not match ends the readable part there.
"""

import os
import struct
import zlib

MAGIC = b'DLJRNL01'
SCENE = 1
DEMO = 2
_HEAD = struct.Struct('<BII')


class JournalError(ValueError):
    """The file is not a journal of this package."""


def read_journal(path: str):
    """
    Return (records, n_bad): the (kind, payload bytes) records of a journal file, in order.

    ``n_bad`` is 1 when the file ends in a torn or corrupt record (everything from
    there on is left out), else 0. Raises :class:`JournalError` for a file that is
    not a journal.
    """
    with open(path, 'rb') as f:
        blob = f.read()
    if blob[:len(MAGIC)] != MAGIC:
        raise JournalError(f'{path} is not a deep_learch_ros journal (bad magic)')
    records, pos = [], len(MAGIC)
    while pos < len(blob):
        if pos + _HEAD.size > len(blob):
            return records, 1
        kind, length, crc = _HEAD.unpack_from(blob, pos)
        payload = blob[pos + _HEAD.size:pos + _HEAD.size + length]
        if kind not in (SCENE, DEMO) or len(payload) != length \
                or zlib.crc32(payload) != crc:
            return records, 1
        records.append((kind, payload))
        pos += _HEAD.size + length
    return records, 0


class Journal:
    """An open journal file: :meth:`append` records, :meth:`rewrite` to compact it."""

    def __init__(self, path: str):
        self.path = path
        # The checkpoint's folder may not exist yet (save_checkpoint makes it too).
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        if not os.path.exists(path) or os.path.getsize(path) == 0:
            self._write_new(path, [])
        self._file = open(path, 'ab', buffering=0)
        self.size = os.path.getsize(path)

    @staticmethod
    def _encode(kind: int, payload: bytes) -> bytes:
        return _HEAD.pack(kind, len(payload), zlib.crc32(payload)) + payload

    def _write_new(self, path: str, records) -> None:
        tmp = path + '.tmp'
        with open(tmp, 'wb') as f:
            f.write(MAGIC)
            for kind, payload in records:
                f.write(self._encode(kind, payload))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)

    def append(self, kind: int, payload: bytes) -> None:
        """Write one record (one system call: a kill leaves it whole or torn, never mixed)."""
        record = self._encode(kind, payload)
        self._file.write(record)
        self.size += len(record)

    def rewrite(self, records) -> None:
        """Replace the file by exactly ``records`` (atomically: a new file, then a rename)."""
        self._file.close()
        self._write_new(self.path, records)
        self._file = open(self.path, 'ab', buffering=0)
        self.size = os.path.getsize(self.path)

    def close(self) -> None:
        """Close the file."""
        self._file.close()
