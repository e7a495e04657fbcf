"""A buffer a round fills afresh each time, kept between rounds while nothing else holds it.

A 500-robot round on a 1000x1000 map fills two large arrays every round: the region mask
(18 MB) and the stacked cell tables (45 MB). Fresh arrays of that size come from the kernel as
new pages, which it zeroes on first touch: 4-5 ms a round, and page faults from two threads
wait on each other, so that part did not shorten with a second thread (measured). Reusing one
buffer avoids both.

Reuse must never change an array somebody still reads: a caller may keep a request's mask or
a cached table after the round. So the buffer is handed out again only when no array made
from it is alive (numpy's views keep a reference to the array that owns their memory, so its
reference count says so: the count is compared with the one read when the buffer was made and
nothing else held it, so no interpreter's own count of references is assumed); otherwise a new
one is made and the old one is left to its holders.
"""

from __future__ import annotations

import math
import sys
import threading

import numpy as np


class Reusable:
    """One buffer, handed out as an uninitialised array of any shape and dtype that fits.

    ``take`` returns a view of the kept buffer when no view of it is alive, else of a new one.
    Safe to share between threads (a lock guards the swap)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._buf: np.ndarray | None = None
        self._alone = 0  # the buffer's reference count when no view of it is alive

    def take(self, shape, dtype) -> np.ndarray:
        dtype = np.dtype(dtype)
        nbytes = math.prod(shape) * dtype.itemsize
        with self._lock:
            buf = self._buf
            if buf is None or buf.nbytes < nbytes or sys.getrefcount(buf) > self._alone:
                # a quarter to spare when it grows: a window a few cells larger fits next time
                size = nbytes if buf is None or buf.nbytes >= nbytes else nbytes + nbytes // 4
                buf = self._buf = np.empty(max(size, 1), dtype=np.uint8)
                # its count now, with nothing else holding it, read the way it is read above
                self._alone = sys.getrefcount(buf)
            return buf[:nbytes].view(dtype).reshape(shape)


class ZeroedMask:
    """A bool buffer kept between calls that is all False when handed out, at the cost of the
    cells its last user set rather than of the whole buffer.

    ``take(size, undo)`` returns ``size`` False values, views of the kept buffer when no view
    of it is alive (then ``undo(buf)``, the previous user's, first clears the cells that user
    set), else of a new zeroed one. The caller sets its cells through the returned array, then
    calls :meth:`seal`. Between calls the buffer is read-only, and numpy refuses to make a view
    of a read-only array writeable, so no holder of a view can leave a stray True behind.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._buf: np.ndarray | None = None
        self._alone = 0
        self._undo = None

    def take(self, size: int, undo) -> np.ndarray:
        with self._lock:
            buf = self._buf
            if buf is None or buf.size < size or sys.getrefcount(buf) > self._alone:
                grown = size if buf is None or buf.size >= size else size + size // 4
                buf = self._buf = np.zeros(max(grown, 1), dtype=np.bool_)
                self._alone = sys.getrefcount(buf)  # as in Reusable.take
            else:
                buf.flags.writeable = True
                if self._undo is not None:
                    self._undo(buf)
            self._undo = undo
            return buf[:size]

    def seal(self) -> None:
        """The caller has written its cells: the buffer is read-only until the next take."""
        with self._lock:
            if self._buf is not None:
                self._buf.flags.writeable = False
