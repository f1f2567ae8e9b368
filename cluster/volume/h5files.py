"""Files that HDF5 reads and writes through h5py's file-object driver.

::

    write_bricks --h5py.File(HeldWrites)--> .OUT.h5.XXXX.tmp --fsync, rename--> OUT.h5
    PreparedFile  --h5py.File(Padded)----> a truncated file's root attributes

HDF5 does not recover from a write that fails: a full disk makes it report
from destructors, retry the flush on close and can crash the interpreter at
exit. :class:`HeldWrites` never lets a write fail under HDF5: the first
failure is kept in ``error`` and that write and every later one go to memory
(reads see them), so the file still closes cleanly; the writer asks
``error`` after each step, stops and removes the temporary file. What is held
in memory is bounded by the one step in progress (one brick's datasets) and
the metadata written on close.
"""

from __future__ import annotations

import os
from pathlib import Path


class _Positioned:
    """A descriptor ``fd`` read and written at ``pos`` in a file of ``size`` bytes:
    the file-object protocol's position, ``read`` over the subclass's
    ``readinto``, and ``close``."""

    fd: int
    pos: int
    size: int

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        base = {os.SEEK_SET: 0, os.SEEK_CUR: self.pos, os.SEEK_END: self.size}[whence]
        self.pos = base + offset
        return self.pos

    def tell(self) -> int:
        return self.pos

    def readinto(self, buf: bytearray | memoryview) -> int:
        raise NotImplementedError

    def read(self, size: int = -1) -> bytes:
        buf = bytearray(self.size - self.pos if size < 0 else size)
        return bytes(buf[: self.readinto(buf)])

    def close(self) -> None:
        """Close the descriptor (idempotent)."""
        fd, self.fd = self.fd, -1
        if fd >= 0:
            os.close(fd)


class HeldWrites(_Positioned):
    """An open file for HDF5 (``read``/``readinto``/``write``/``seek``/``truncate``/``flush``).

    Writes go through ``os.pwrite`` until one fails; from then on they are kept
    in memory. ``check()`` raises the kept ``OSError``; ``sync()`` flushes to
    the device (a file system that reports a full disk only then is caught).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        self.pos = 0
        self.size = 0
        self.error: OSError | None = None
        self.vanished = False  # check() found the temporary file gone from its name
        self.held: list[tuple[int, bytes]] = []  # (offset, bytes) written after the failure

    # The file-object protocol h5py's driver uses.
    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data).cast("B")
        n = len(view)
        if self.error is None:
            try:
                done = 0
                while done < n:
                    done += os.pwrite(self.fd, view[done:], self.pos + done)
            except OSError as exc:
                self.error = exc
        if self.error is not None:
            self.held.append((self.pos, bytes(view)))
        self.pos += n
        self.size = max(self.size, self.pos)
        return n

    def readinto(self, buf: bytearray | memoryview) -> int:
        out = memoryview(buf).cast("B")
        n = max(0, min(len(out), self.size - self.pos))
        got = 0
        try:
            while got < n:
                part = os.pread(self.fd, n - got, self.pos + got)
                if not part:
                    break
                out[got : got + len(part)] = part
                got += len(part)
        except OSError as exc:
            self.error = self.error or exc
        out[got:n] = bytes(n - got)  # past the file's end: what was never written reads as 0
        for start, data in self.held:
            lo, hi = max(start, self.pos), min(start + len(data), self.pos + n)
            if lo < hi:
                out[lo - self.pos : hi - self.pos] = data[lo - start : hi - start]
        self.pos += n
        return n

    def truncate(self, size: int | None = None) -> int:
        size = self.pos if size is None else size
        if self.error is None:
            try:
                os.ftruncate(self.fd, size)
            except OSError as exc:
                self.error = exc
        self.size = size
        return size

    def flush(self) -> None:
        pass  # pwrite leaves nothing buffered here; sync() forces it to the device

    # The writer's side.
    def check(self) -> None:
        """Raise the first failed write (or a temporary file removed meanwhile)."""
        if self.error is None and self.removed():
            self.vanished = True
            self.error = FileNotFoundError(2, os.strerror(2), str(self.path))
        if self.error is not None:
            raise self.error

    def removed(self) -> bool:
        """True when the temporary file (or its folder) is gone from its name (while open)."""
        try:
            st, mine = os.stat(self.path), os.fstat(self.fd)
        except OSError:
            return True
        return (st.st_dev, st.st_ino) != (mine.st_dev, mine.st_ino)

    def sync(self) -> None:
        """fsync the written file; any failure is kept in ``error`` and raised."""
        if self.error is None:
            try:
                os.fsync(self.fd)
            except OSError as exc:
                self.error = exc
        self.check()


class Padded(_Positioned):
    """A file read as if it had ``size`` bytes (zeros past its end): HDF5 opens a
    truncated file through it, to read what survived (root attributes)."""

    def __init__(self, path: str | Path, size: int) -> None:
        self.fd = os.open(path, os.O_RDONLY)
        self.pos, self.size = 0, size

    def readinto(self, buf: bytearray | memoryview) -> int:
        out = memoryview(buf).cast("B")
        n = max(0, min(len(out), self.size - self.pos))
        part = os.pread(self.fd, n, self.pos)
        out[: len(part)] = part
        out[len(part) : n] = bytes(n - len(part))
        self.pos += n
        return n

    def write(self, data: bytes) -> int:
        raise OSError(9, "read only")

    def truncate(self, size: int | None = None) -> int:
        raise OSError(9, "read only")

    def flush(self) -> None:
        pass
