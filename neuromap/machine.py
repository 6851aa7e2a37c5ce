"""What the machine under neuromap offers a process: the cores it may use, and advice to the
kernel about pages of memory (``madvise``). Only ever about speed: nothing here changes a
result."""
from __future__ import annotations

import os

__all__ = ["usable_cores", "advise", "MADV_WILLNEED", "MADV_HUGEPAGE", "MADV_POPULATE_READ"]


def usable_cores() -> int:
    """CPUs this process may run on (its affinity mask where the platform has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


#: ``madvise(2)`` advice values (Linux): read pages ahead, asynchronously; back a range with
#: transparent huge pages; fault a range's pages in now, reading them from the file if need be
#: (Linux >= 5.14; blocks the calling thread, not the interpreter: see :func:`advise`).
MADV_WILLNEED, MADV_HUGEPAGE, MADV_POPULATE_READ = 3, 14, 22


def _libc_madvise():
    if not hasattr(os, "uname") or os.uname().sysname != "Linux":
        return None
    try:
        import ctypes

        f = ctypes.CDLL(None, use_errno=True).madvise
        f.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
        f.restype = ctypes.c_int
        return f
    except (OSError, AttributeError):  # pragma: no cover
        return None


_madvise = _libc_madvise()


def advise(addr: int, nbytes: int, advice: int) -> bool:
    """``madvise(2)`` the whole pages of ``[addr, addr + nbytes)`` (``addr`` an address, such as an
    array's ``.ctypes.data``): whether the kernel took it. Called through ctypes, which releases
    the interpreter lock, so a thread can fault pages in (``MADV_POPULATE_READ``) while others
    run. Advice is only ever about speed: a refusal (another OS, an older kernel) costs nothing
    else, so callers may ignore the result."""
    if _madvise is None:
        return False
    a, b = addr & ~4095, (addr + nbytes + 4095) & ~4095
    if advice == MADV_HUGEPAGE:   # only pages wholly inside the range: the advice changes their backing
        a, b = (addr + 4095) & ~4095, (addr + nbytes) & ~4095
    return b > a and _madvise(a, b - a, advice) == 0
