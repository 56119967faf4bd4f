"""The learner's journal: what a killed process wrote comes back, damage is cut off."""

import struct
import zlib

from deep_learch_ros.online_training.journal import (DEMO, Journal, JournalError, MAGIC,
                                                     read_journal, SCENE)
import pytest

RECORDS = [(SCENE, b'scene-0' * 30), (DEMO, b'\x00\x01demo'), (DEMO, b''), (SCENE, b'x' * 5000)]


def _write(path, records):
    journal = Journal(str(path))
    for kind, payload in records:
        journal.append(kind, payload)
    journal.close()


def _offsets(records):
    """Byte offset of each record, from the documented layout (9-byte head + payload)."""
    pos, out = len(MAGIC), []
    for _, payload in records:
        out.append(pos)
        pos += 9 + len(payload)
    return out, pos


def test_records_come_back_in_order_and_the_layout_is_as_documented(tmp_path):
    path = tmp_path / 'a.journal'
    _write(path, RECORDS)
    assert read_journal(str(path)) == (RECORDS, 0)
    blob = path.read_bytes()
    offsets, end = _offsets(RECORDS)
    assert len(blob) == end
    kind, length, crc = struct.unpack_from('<BII', blob, offsets[3])
    assert (kind, length, crc) == (SCENE, 5000, zlib.crc32(b'x' * 5000))
    # Reopening appends after what is there.
    journal = Journal(str(path))
    journal.append(DEMO, b'later')
    journal.close()
    assert read_journal(str(path))[0] == RECORDS + [(DEMO, b'later')]


@pytest.mark.parametrize('cut', [1, 5, 9, 100])
def test_a_torn_last_record_is_left_out(tmp_path, cut):
    path = tmp_path / 'a.journal'
    _write(path, RECORDS)
    path.write_bytes(path.read_bytes()[:-cut])
    assert read_journal(str(path)) == (RECORDS[:3], 1)


def test_a_corrupt_record_ends_the_readable_part(tmp_path):
    path = tmp_path / 'a.journal'
    _write(path, RECORDS)
    blob = bytearray(path.read_bytes())
    offsets, _ = _offsets(RECORDS)
    blob[offsets[1] + 9] ^= 0xFF                     # a payload byte of record 1
    path.write_bytes(bytes(blob))
    assert read_journal(str(path)) == (RECORDS[:1], 1)


def test_not_a_journal_is_refused(tmp_path):
    path = tmp_path / 'a.journal'
    path.write_bytes(b'PK\x03\x04 something else entirely')
    with pytest.raises(JournalError, match='not a deep_learch_ros journal'):
        read_journal(str(path))


def test_rewrite_keeps_exactly_the_given_records(tmp_path):
    path = tmp_path / 'a.journal'
    journal = Journal(str(path))
    for kind, payload in RECORDS:
        journal.append(kind, payload)
    journal.rewrite(RECORDS[2:])
    journal.append(DEMO, b'after')
    journal.close()
    assert read_journal(str(path)) == (RECORDS[2:] + [(DEMO, b'after')], 0)
    assert not (tmp_path / 'a.journal.tmp').exists()


def test_a_journal_in_a_folder_not_made_yet_makes_it(tmp_path):
    # The learner's checkpoint may name a folder that does not exist yet.
    path = tmp_path / 'not' / 'yet' / 'a.journal'
    _write(path, RECORDS[:2])
    assert read_journal(str(path)) == (RECORDS[:2], 0)
