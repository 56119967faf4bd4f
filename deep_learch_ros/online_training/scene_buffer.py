"""
The learner's store of what it receives: scenes and serialized demonstrations, paired by stamp.

A demonstration is paired with its scene strictly by its header stamp, which the
demonstrator sets to the scene's ``map_load_time``; one for a scene not (yet) received
waits, bounded, for ``pending_timeout`` seconds. Memory is bounded: ``max_scenes``
scenes and ``max_demos`` demonstrations in all (beyond either, the oldest scenes are
dropped with their demonstrations, counted), ``max_demos_per_scene`` each,
``max_pending`` waiting (beyond that, counted drops). Everything accepted is written
to the journal first, when there is one.
"""

import struct
import threading

from .journal import DEMO, SCENE
from ..learning.online import SceneRecord


def serialized_stamp_key(data: bytes) -> int:
    """
    Return the header stamp (ns) of a serialized std_msgs/Header-first message.

    CDR puts a 4-byte encapsulation header first (its second byte 1 for little
    endian), then ``header.stamp.sec`` (int32) and ``nanosec`` (uint32).
    """
    order = '<' if data[1] == 1 else '>'
    sec, nanosec = struct.unpack(order + 'iI', data[4:12])
    return sec * 1_000_000_000 + nanosec


class SceneBuffer:
    """
    Scenes and serialized demonstrations received, paired by stamp; bounded; thread-safe.

    It also remembers what the training process has not been handed yet
    (:meth:`take_new`), and writes everything it accepts to the journal first.
    """

    def __init__(self, max_scenes: int, max_demos_per_scene: int, max_demos: int,
                 max_pending: int, pending_timeout: float, journal=None):
        self.lock = threading.Lock()
        self.scenes = {}             # key -> {'values', 'info', 'frame_id', 'raw'}
        self.demos = {}              # key -> list of serialized demonstrations
        self.pending = []            # (arrival time, key, bytes) for unknown scenes
        self.max_scenes = max_scenes
        self.max_demos_per_scene = max_demos_per_scene
        self.max_demos = max_demos
        self.n_demos = 0             # kept, all scenes together
        self.max_pending = max_pending
        self.pending_timeout = pending_timeout
        self.journal = journal
        self.counts = {'scenes': 0, 'received': 0, 'dropped_unknown_scene': 0,
                       'dropped_bad': 0, 'dropped_overflow': 0, 'refused_maps': 0}
        self.newest = None
        self._new_scenes, self._new_demos, self._dropped = [], [], []
        self._live_bytes = 0

    def set_limits(self, **limits) -> None:
        """Change limits (the constructor's keywords) now; a lowered one drops at once."""
        with self.lock:
            for name, value in limits.items():
                setattr(self, name, value)
            self._drop_beyond_max_scenes()
            while self.n_demos > self.max_demos and len(self.scenes) > 1:
                self._drop_oldest_scene()
            while len(self.pending) > self.max_pending:
                self.pending.pop(0)
                self.counts['dropped_unknown_scene'] += 1

    def add_scene(self, key, values, info, frame_id, raw: bytes):
        """Store a scene (``raw``: its serialized OccupancyGrid), then its waiting demos."""
        with self.lock:
            if key in self.scenes:
                return
            self._journal(SCENE, raw)
            self.scenes[key] = {'values': values, 'info': info, 'frame_id': frame_id,
                                'raw': raw}
            self.demos[key] = []
            self._live_bytes += len(raw)
            self._new_scenes.append(key)
            self.newest = key
            self.counts['scenes'] += 1
            self._drop_beyond_max_scenes()
            waiting = [p for p in self.pending if p[1] == key]
            self.pending = [p for p in self.pending if p[1] != key]
            for _, _, data in waiting:
                self._keep(key, data)

    def add_demo(self, data: bytes, arrival: float, journal: bool = True):
        """Store a serialized demonstration, or hold it while its scene is unknown."""
        try:
            key = serialized_stamp_key(data)
        except (struct.error, IndexError):
            self.counts['dropped_bad'] += 1
            return
        with self.lock:
            if journal:
                self._journal(DEMO, data)
            if key in self.scenes:
                self._keep(key, data)
                return
            if len(self.pending) >= self.max_pending:
                self.pending.pop(0)
                self.counts['dropped_unknown_scene'] += 1
            self.pending.append((arrival, key, data))

    def _drop_beyond_max_scenes(self):
        while len(self.scenes) > self.max_scenes:
            self._drop_oldest_scene()

    def _drop_oldest_scene(self):
        oldest = min(self.scenes)
        dropped = self.demos.pop(oldest)
        self._live_bytes -= len(self.scenes.pop(oldest)['raw']) + sum(len(d) for d in dropped)
        self.n_demos -= len(dropped)
        self.counts['dropped_overflow'] += len(dropped)
        self._dropped.append(oldest)

    def _keep(self, key, data):
        # Full: the oldest scenes go, with their demonstrations (the newest data
        # matter most to an online learner), but never the scene this one is for.
        while self.n_demos >= self.max_demos and min(self.scenes) != key:
            self._drop_oldest_scene()
        if len(self.demos[key]) >= self.max_demos_per_scene or self.n_demos >= self.max_demos:
            self.counts['dropped_overflow'] += 1
            return
        self.demos[key].append(data)
        self._new_demos.append((key, data))
        self._live_bytes += len(data)
        self.n_demos += 1
        self.counts['received'] += 1

    def _journal(self, kind, data):
        if self.journal is None:
            return
        self.journal.append(kind, data)
        # Compact once the file holds mostly what was dropped since.
        if self.journal.size > 2 * self._live_bytes + (1 << 20):
            self.journal.rewrite(self.live_records())

    def live_records(self):
        """Return the journal records of what is kept (caller holds the lock)."""
        records = [(SCENE, s['raw']) for s in self.scenes.values()]
        records += [(DEMO, d) for k in self.scenes for d in self.demos[k]]
        return records + [(DEMO, d) for _, _, d in self.pending]

    def expire(self, now: float):
        """Drop the demonstrations that waited too long for their scene."""
        with self.lock:
            keep = [p for p in self.pending if now - p[0] <= self.pending_timeout]
            self.counts['dropped_unknown_scene'] += len(self.pending) - len(keep)
            self.pending = keep

    def take_new(self):
        """Return (new SceneRecords, new (key, bytes) demonstrations, dropped keys)."""
        with self.lock:
            scenes = [SceneRecord(k, self.scenes[k]['values'],
                                  float(self.scenes[k]['info'].resolution),
                                  (self.scenes[k]['info'].origin.position.x,
                                   self.scenes[k]['info'].origin.position.y),
                                  self.scenes[k]['frame_id'])
                      for k in self._new_scenes if k in self.scenes]
            demos = [(k, d) for k, d in self._new_demos if k in self.scenes]
            dropped = self._dropped
            self._new_scenes, self._new_demos, self._dropped = [], [], []
        return scenes, demos, dropped

    def resend_all(self):
        """Mark everything as new (for a training process started again)."""
        with self.lock:
            self._new_scenes = sorted(self.scenes)
            self._new_demos = [(k, d) for k in self._new_scenes for d in self.demos[k]]
            self._dropped = []
