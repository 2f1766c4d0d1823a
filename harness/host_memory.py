"""Peak host memory per phase of a run: where the bytes go, measured rather than assumed.

A phase is a `with phase("name"):` block; phases nest, and a nested phase's key is its parent's
key, "/", its own name (e.g. "render/lucy/oracle"). A phase's peak is the largest resident set
of the process while it ran. On the PoCL device the "device" buffers are host memory of this
process too, so the peak counts them as well.

How: on Linux, writing "5" to /proc/self/clear_refs resets the process's high-water mark (VmHWM
of /proc/self/status), so each phase resets it when it starts and reads it when it ends; a
parent's peak is the largest of what it read before each child started and what each child read.
Where the reset is refused (another kernel, no procfs), the peak is ru_maxrss, the process's peak
so far, which is an upper bound of the phase's own (`METHOD` says which was used).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import resource
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

STATUS = "/proc/self/status"
CLEAR_REFS = "/proc/self/clear_refs"


def _status_kib(field: str) -> int | None:
    try:
        with open(STATUS) as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def rss_bytes() -> int:
    """The process's resident set now (VmRSS), 0 where it cannot be read."""
    kib = _status_kib("VmRSS")
    return kib * 1024 if kib is not None else 0


def _maxrss_bytes() -> int:
    ru = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return ru if sys.platform == "darwin" else ru * 1024  # bytes on macOS, KiB on Linux


def _reset_peak() -> bool:
    try:
        with open(CLEAR_REFS, "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _read_peak() -> int:
    kib = _status_kib("VmHWM") if METHOD == "vmhwm" else None
    return kib * 1024 if kib is not None else _maxrss_bytes()


METHOD = "vmhwm" if _reset_peak() and _status_kib("VmHWM") is not None else "ru_maxrss"


@dataclass
class _Open:
    key: str
    start: int  # resident bytes when the phase began
    peak: int = 0  # the largest high-water mark read so far inside it


_stack: list[_Open] = []
_done: dict[str, dict[str, int]] = {}


def _fold_into_parent() -> None:
    """The high-water mark since the last reset, into the innermost open phase."""
    if _stack:
        _stack[-1].peak = max(_stack[-1].peak, _read_peak())


@contextmanager
def phase(name: str) -> Iterator[_Open]:
    """Record the peak resident bytes of the block under the key of `name` (nested: parent/name);
    `with phase(name) as p:` gives the record, whose `peak` and `start` are final after the block."""
    key = f"{_stack[-1].key}/{name}" if _stack else name
    _fold_into_parent()
    if METHOD == "vmhwm":
        _reset_peak()
    record = _Open(key, rss_bytes())
    _stack.append(record)
    try:
        yield record
    finally:
        _fold_into_parent()
        done = _stack.pop()
        # the kernel's counters lag by a few pages per thread: a phase's peak is at least its start
        done.peak = max(done.peak, done.start)
        _done[key] = {"peak_rss_bytes": done.peak, "start_rss_bytes": done.start}
        if _stack:  # the parent saw at least this child's peak
            _stack[-1].peak = max(_stack[-1].peak, done.peak)


def take(prefix: str = "") -> dict[str, dict[str, int]]:
    """The finished phases `prefix` and those nested in it ("" for all), removed from the record."""
    out = {k: v for k, v in _done.items() if not prefix or k == prefix or k.startswith(prefix + "/")}
    for k in out:
        del _done[k]
    return out


def _libc():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return libc if hasattr(libc, "malloc_trim") else None
    except OSError:
        return None


_LIBC = _libc()


def release_free_memory() -> None:
    """Hand the C heap's free pages back to the system (glibc's malloc_trim; nothing elsewhere):
    the buffers of a finished build or trace are freed into the heap, whose top stays resident
    under what later steps allocate, so a step's peak would count the last one's garbage."""
    if _LIBC is not None:
        _LIBC.malloc_trim(0)
