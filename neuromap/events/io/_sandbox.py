"""Run the native event decoders (aedat for Zstandard AEDAT4 files and the ones neuromap's kernel
does not parse, h5py) in disposable child processes.

Why: on damaged files these libraries can abort the interpreter or loop forever (measurements in
:mod:`neuromap.events.io._worker`). Design:

* a **zygote** (``python -c "...zygote_main(fd)"``, started once per neuromap process, on first
  use) imports numpy and the decoders and then only forks workers on request;
* a **worker** serves any number of files over a socket, and hands the decoded events over in a
  shared-memory file (four 16 MB slots, a memfd; the socket carries only their slot numbers); an
  idle worker is kept for reuse (at most :data:`MAX_IDLE`), one that crashed, stalled or was
  abandoned mid-file is killed and replaced (one fork, tens of ms);
* the parent waits for each message at most :data:`TIMEOUT_S` seconds (environment variable
  ``NEUROMAP_DECODER_TIMEOUT_S``); a decoder that makes no progress for that long is killed and the
  file reported as damaged.

Use :func:`stream`: it yields header dicts, EVENT_DTYPE arrays and ``(t, x, y, p)`` column tuples
(views of a shared-memory slot, valid until the next item is asked for: the registry packs and
validates them at once), and raises UserError."""
from __future__ import annotations

import atexit
import json
import mmap
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Iterator, Optional, Union

import numpy as np

from neuromap.errors import UserError
from neuromap.events import EVENT_DTYPE, clone_events

TIMEOUT_S = float(os.environ.get("NEUROMAP_DECODER_TIMEOUT_S", "120"))
#: How long the zygote may take to start (seconds).
ZYGOTE_START_TIMEOUT_S = 120.0
#: Idle workers kept for reuse.
MAX_IDLE = 2
#: Shared-memory transfer: four slots of this many bytes (1,048,576 EVENT_DTYPE events each), so
#: that the worker decodes into some while the parent packs another.
SLOT_BYTES = 16 << 20
N_SLOTS = 4
#: The zygote's answer when its reader sources are not the ones this process imported.
STALE = b"STALE!!!"

_lock = threading.Lock()
_idle: list["_Worker"] = []
_zygote: Optional["_Zygote"] = None
#: How many worker processes this process has started (tests and benchmarks read it).
started = 0


class _Zygote:
    def __init__(self, expected: str = ""):
        import neuromap

        parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        env = dict(os.environ)
        root = str(Path(neuromap.__file__).resolve().parent.parent)
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        # glibc: serve the decoders' per-packet arrays (aedat: 10,000 events, 130 kB, just above
        # glibc's 128 kB mmap threshold in a fresh process) from the heap instead of a fresh mmap
        # each; measured, aedat decoding in the worker took 25-28 CPU ms per million events
        # without this and 15 with it (the library alone in a long-lived process: 13-16)
        env.setdefault("MALLOC_MMAP_THRESHOLD_", str(32 << 20))
        env.setdefault("MALLOC_TRIM_THRESHOLD_", str(128 << 20))
        code = ("import sys; from neuromap.events.io._worker import zygote_main; "
                "zygote_main(int(sys.argv[1]), sys.argv[2])")
        from neuromap.events.io import CODE_FINGERPRINT

        self.proc = subprocess.Popen([sys.executable, "-c", code, str(child.fileno()), expected or CODE_FINGERPRINT],
                                     pass_fds=(child.fileno(),),
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, env=env, close_fds=True)
        child.close()
        self.ctl = parent
        self.owner = os.getpid()
        self.first = True

    def alive(self) -> bool:
        return self.owner == os.getpid() and self.proc.poll() is None

    def fork_worker(self) -> tuple[int, Connection, Optional[mmap.mmap]]:
        
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        shm_fd, shm = None, None
        try:   # shared memory for the events (a memfd: no file, freed with its last user)
            shm_fd = os.memfd_create("neuromap-decoder", getattr(os, "MFD_CLOEXEC", 0))
            os.ftruncate(shm_fd, SLOT_BYTES * N_SLOTS)
            shm = mmap.mmap(shm_fd, SLOT_BYTES * N_SLOTS)
        except (AttributeError, OSError, ValueError):
            if shm_fd is not None:
                os.close(shm_fd)
            shm_fd, shm = None, None
        try:
            socket.send_fds(self.ctl, [b"W"], [theirs.fileno()] + ([shm_fd] if shm_fd is not None else []))
            self.ctl.settimeout(ZYGOTE_START_TIMEOUT_S if self.first else 30.0)
            data = b""
            while len(data) < 8:
                part = self.ctl.recv(8 - len(data))
                if not part:
                    raise OSError("zygote closed its socket")
                data += part
            self.first = False
            if data == STALE:
                from neuromap.events.io import CodeChangedError

                raise CodeChangedError("neuromap's recording readers changed on disk while this process was "
                                       "running (its decoder process would run other code than it): run the "
                                       "command again")
        finally:
            theirs.close()
            if shm_fd is not None:
                os.close(shm_fd)
        return struct.unpack("<q", data)[0], Connection(mine.detach()), shm

    def close(self) -> None:
        try:
            self.ctl.close()
        except Exception:
            pass
        try:
            self.proc.wait(timeout=5)
        except Exception:
            try:
                self.proc.kill()
            except Exception:
                pass


class _Worker:
    def __init__(self):
        global _zygote, started
        for attempt in range(2):
            if _zygote is None or not _zygote.alive():
                _zygote = _Zygote()
            try:
                self.pid, self.conn, self.shm = _zygote.fork_worker()
                break
            except OSError:
                _zygote.close()
                _zygote = None
                if attempt:
                    raise UserError("cannot start a decoder process (the decoder zygote does not answer; "
                                    "are aedat and h5py importable?)") from None
        self.owner = os.getpid()
        started += 1

    def alive(self) -> bool:
        if self.owner != os.getpid():
            return False
        try:
            os.kill(self.pid, 0)
            return True
        except OSError:
            return False

    def kill(self) -> None:
        if self.owner == os.getpid():
            try:
                os.kill(self.pid, signal.SIGKILL)
            except OSError:
                pass
        try:
            self.conn.close()
        except Exception:
            pass
        if self.shm is not None:
            try:
                self.shm.close()
            except Exception:
                pass


def _acquire() -> _Worker:
    """An idle worker, else a new one."""
    with _lock:
        for w in list(_idle):
            if not w.alive():
                _idle.remove(w)
                w.kill()
        if _idle:
            return _idle.pop()
        return _Worker()


def _release(w: _Worker) -> None:
    """Keep ``w`` for reuse (at most :data:`MAX_IDLE` idle workers), else stop it."""
    with _lock:
        if not w.alive():
            w.kill()
            return
        _idle.append(w)
        while len(_idle) > MAX_IDLE:
            _idle.pop(0).kill()


@atexit.register
def shutdown() -> None:
    """Stop the idle workers and the zygote (both also end when this process ends)."""
    global _zygote
    with _lock:
        while _idle:
            _idle.pop().kill()
        if _zygote is not None and _zygote.owner == os.getpid():
            _zygote.close()
        _zygote = None


def _records(buf: bytes):
    """Split one message into ``(tag, memoryview)`` records."""
    mv = memoryview(buf)
    pos, n = 0, len(buf)
    while pos < n:
        if pos + 9 > n:
            raise ValueError("truncated record header")
        tag = bytes(mv[pos:pos + 1])
        size = struct.unpack_from("<Q", buf, pos + 1)[0]
        pos += 9
        if pos + size > n:
            raise ValueError("truncated record")
        yield tag, mv[pos:pos + size]
        pos += size


def _give_back(w: _Worker, slot: int, source, label: str) -> None:
    """Acknowledge ``slot`` to worker ``w``: it may decode into it again."""
    try:
        w.conn.send_bytes(b"A" + bytes([slot]))
    except (OSError, EOFError):
        raise UserError(f"{source}: the {label} decoder crashed on this file; the file is "
                        f"damaged or not a valid {label} file") from None


def stream(kind: str, path, chunk_events: int, *, source: str,
           label: str) -> Iterator[Union[dict, np.ndarray, tuple]]:
    """Decode ``path`` with decoder ``kind`` in a worker; yield header dicts and event arrays.

    Raises UserError naming ``source`` when the decoder reports an error, crashes or stalls. A
    worker whose reply was read to its end is reused; closing the generator before that kills it
    (it may be blocked writing to the socket, or wait for slots never acknowledged)."""
    w = _acquire()
    _request(w, {"kind": kind, "path": str(path), "chunk": int(chunk_events)}, source, label)
    yield from _replies(w, source, label)


def _request(w: _Worker, req: dict, source, label: str) -> None:
    try:
        w.conn.send_bytes(json.dumps(req).encode())
    except (OSError, EOFError):
        w.kill()
        raise UserError(f"{source}: the {label} decoder process could not be reached") from None


def _replies(w: _Worker, source, label: str) -> Iterator[Union[dict, np.ndarray, tuple]]:
    """The replies of ``w`` to its request, to their end (:func:`stream`)."""
    done = False
    try:
        while not done:
            if not w.conn.poll(TIMEOUT_S):
                raise UserError(f"{source}: the {label} decoder made no progress for {TIMEOUT_S:g} s "
                                f"(the file is probably damaged)")
            try:
                buf = w.conn.recv_bytes()
            except (EOFError, OSError):
                raise UserError(f"{source}: the {label} decoder crashed on this file; the file is damaged "
                                f"or not a valid {label} file") from None
            items = []
            try:
                for tag, payload in _records(buf):
                    if tag == b"K":   # the decoder's columns in a slot: views, freed when the consumer is done
                        msg = json.loads(bytes(payload).decode())
                        slot, count = int(msg["slot"]), int(msg["n"])
                        if w.shm is None or not 0 <= slot < N_SLOTS:
                            raise ValueError("bad shared-memory columns record")
                        if "struct" in msg:      # the decoder's own records: fields are strided views
                            st = np.dtype(msg["struct"])
                            if count * st.itemsize > SLOT_BYTES or len(msg["fields"]) != 4:
                                raise ValueError("bad shared-memory struct record")
                            rows = np.frombuffer(w.shm, dtype=st, count=count, offset=slot * SLOT_BYTES)
                            cols = [rows[f] for f in msg["fields"]]
                            if any(c.dtype.kind not in "iub" for c in cols):
                                raise ValueError("bad shared-memory struct record")
                            items.append((tuple(cols), slot))
                            continue
                        dts = [np.dtype(d) for d in msg["dtypes"]]
                        cap = int(msg.get("cap", count))     # rows from one column to the next
                        if (len(dts) != 4 or not 0 <= count <= cap or cap * sum(d.itemsize for d in dts) > SLOT_BYTES
                                or any(d.kind not in "iub" for d in dts)):
                            raise ValueError("bad shared-memory columns record")
                        off, cols = slot * SLOT_BYTES, []
                        for d in dts:
                            cols.append(np.frombuffer(w.shm, dtype=d, count=count, offset=off))
                            off += cap * d.itemsize
                        items.append((tuple(cols), slot))
                    elif tag == b"S":
                        slot, count = struct.unpack("<BQ", payload)
                        if w.shm is None or slot >= N_SLOTS or count * EVENT_DTYPE.itemsize > SLOT_BYTES:
                            raise ValueError("bad shared-memory record")
                        items.append(clone_events(np.frombuffer(w.shm, dtype=EVENT_DTYPE, count=count,
                                                                offset=slot * SLOT_BYTES)))
                        w.conn.send_bytes(b"A" + bytes([slot]))     # the slot is free again
                    elif tag == b"C":
                        if payload.nbytes % EVENT_DTYPE.itemsize:
                            raise ValueError("partial event")
                        items.append(clone_events(np.frombuffer(payload, dtype=EVENT_DTYPE)))
                    elif tag == b"J":
                        msg = json.loads(bytes(payload).decode())
                        if msg.get("end") or "error" in msg or "user_error" in msg:
                            done = True     # idle again, whatever the consumer does now
                        items.append(msg)
                    else:
                        raise ValueError(f"unknown record {tag!r}")
            except ValueError as exc:
                raise UserError(f"{source}: internal: unreadable message from the decoder ({exc})") from None
            for item in items:
                if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], tuple):
                    cols, slot = item
                    yield cols          # valid until the consumer asks for the next item
                    del cols
                    _give_back(w, slot, source, label)
                    continue
                if isinstance(item, dict):
                    if "user_error" in item:
                        raise UserError(item["user_error"])
                    if "error" in item:
                        raise UserError(f"{source}: cannot decode {label} file ({item['error']})")
                    if item.get("end"):
                        return
                yield item
    except GeneratorExit:   # closed at a yield: slots it had handed over may never be acknowledged
        done = False
        raise
    finally:
        if done:
            _release(w)
        else:
            w.kill()
