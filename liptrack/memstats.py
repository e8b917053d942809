"""Where a process's memory is: for the soak's report (issue 10).

``process_memory()`` reads the resident set from ``/proc``, the number of
Python objects' memory blocks, and glibc's heap counters (``mallinfo2``): bytes
in use by ``malloc`` callers, bytes free inside the heap (fragmentation), and
bytes in ``mmap``'d blocks. A leak shows as growing ``malloc_in_use_kb`` (or
``py_blocks``); fragmentation as growing ``malloc_free_kb`` with flat in-use.
"""

from __future__ import annotations

import ctypes
import sys
import threading


class _Mallinfo2(ctypes.Structure):
    _fields_ = [
        (n, ctypes.c_size_t)
        for n in (
            "arena",
            "ordblks",
            "smblks",
            "hblks",
            "hblkhd",
            "usmblks",
            "fsmblks",
            "uordblks",
            "fordblks",
            "keepcost",
        )
    ]


def _libc_mallinfo2():  # type: ignore[no-untyped-def]
    if not sys.platform.startswith("linux"):
        return None
    try:
        f = ctypes.CDLL(None).mallinfo2
    except (OSError, AttributeError):  # not glibc >= 2.33
        return None
    f.restype = _Mallinfo2
    return f


_mallinfo2 = _libc_mallinfo2()


def rss_kb(pid: int | str = "self") -> int | None:
    """Resident set of a process, kB (Linux), or None."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def process_memory() -> dict[str, float]:
    """This process's memory figures (kB, counts); keys absent where unknown."""
    out: dict[str, float] = {"py_blocks": float(sys.getallocatedblocks()), "threads": float(threading.active_count())}
    r = rss_kb()
    if r is not None:
        out["rss_kb"] = float(r)
    if _mallinfo2 is not None:
        m = _mallinfo2()
        out["malloc_in_use_kb"] = m.uordblks / 1024.0
        out["malloc_free_kb"] = m.fordblks / 1024.0
        out["malloc_mmap_kb"] = m.hblkhd / 1024.0
    return out
