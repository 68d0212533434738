"""Local mapping on its own thread (`slam.threads: true`), as ORB-SLAM runs it.

Tracking queues each new keyframe; the worker runs `LocalMapper.process` on it. One lock guards
the map: tracking holds it for a whole frame, the worker for its bookkeeping, and the worker
lets go of it while the local BA solves (XLA computes without the GIL), so the next frames
are tracked meanwhile against the map as it was; a worker waiting for the lock goes before
the next frame. Like ORB-SLAM's monocular tracking, no keyframe is inserted while the worker
is busy (ORB-SLAM also interrupts its BA to take one; an XLA solve cannot be interrupted, and
the new points reach tracking only through the local-map search: both cost accuracy).
Results then depend on timing; with threads off (the default) the system is deterministic.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time

import numpy as np

from gr_jax.slam.local_mapping import LocalMapper
from gr_jax.slam.map import KeyFrame, Map


class MappingThread:
    """A daemon worker that processes queued keyframes in order."""

    def __init__(self, mapper: LocalMapper, lock: threading.RLock):
        self.mapper, self.lock = mapper, lock
        self._queue: queue.Queue = queue.Queue()
        self._error: BaseException | None = None
        self._wanted = threading.Event()  # the worker waits for the lock: tracking lets it in
        self._thread = threading.Thread(target=self._run, name="gr_jax-local-mapping",
                                        daemon=True)
        self._thread.start()
        mapper.ba.unlocked = self.unlocked

    @contextlib.contextmanager
    def unlocked(self):
        """Release the map lock inside (only on the worker: tracking keeps it)."""
        if threading.current_thread() is not self._thread:
            yield
            return
        self.lock.release()
        try:
            yield
        finally:
            self._acquire()

    def _acquire(self) -> None:
        self._wanted.set()
        self.lock.acquire()
        self._wanted.clear()

    def yield_to_mapping(self) -> None:
        """Tracking, before it takes the lock for a frame: a waiting worker goes first (the
        lock is not fair, and tracking takes it again at once after every frame)."""
        while self._wanted.is_set():
            time.sleep(1e-4)

    def submit(self, mp: Map, kf: KeyFrame, origin: np.ndarray | None) -> None:
        self._queue.put((mp, kf, origin))  # errors surface at the next frame's start

    def idle(self) -> bool:
        return self._queue.unfinished_tasks == 0

    def wait(self) -> None:
        """Block until every queued keyframe is processed (call without holding the lock)."""
        self._queue.join()
        self.raise_error()

    def raise_error(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise RuntimeError("local mapping thread failed") from err

    def _run(self) -> None:
        while True:
            mp, kf, origin = self._queue.get()
            try:
                self._acquire()
                try:
                    self.mapper.process(mp, kf, origin)
                finally:
                    self.lock.release()
            except BaseException as e:  # reported to the tracking thread
                self._error = e
            finally:
                del mp, kf, origin  # keep no map alive between keyframes
                self._queue.task_done()
