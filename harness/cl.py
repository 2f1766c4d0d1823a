"""OpenCL context, program cache and profiled launches.

The default device is PoCL's CPU device from `pocl-binary-distribution`, so a fresh machine needs
no system OpenCL. Any platform/device can be chosen with a spec ("pocl:0", "NVIDIA", "1:0") in a
config or on the command line, or with PYOPENCL_CTX as pyopencl documents it.

Every timed stage is its own launch on one in-order profiling queue; `Launcher.launch` records
the event under the stage's stable name, and `StageTimes` sums the events of a stage from their
profiling counters (not host clocks). Programs are compiled from `kernels/` with explicit
defines and cached per (source, defines); a compile error raises GridbenchError with the log.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import pyopencl as cl

from harness import KERNELS
from harness.errors import GridbenchError

BASE_OPTIONS = ("-cl-std=CL1.2",)


def _pick(spec: str | None):
    platforms = cl.get_platforms()
    if not platforms:
        raise GridbenchError("no OpenCL platform found (is pocl-binary-distribution installed?)")
    if spec is None and not os.environ.get("PYOPENCL_CTX"):
        for p in platforms:
            if "portable computing language" in p.name.lower() or "pocl" in p.name.lower():
                return p.get_devices()[0]
        return platforms[0].get_devices()[0]
    spec = spec or os.environ["PYOPENCL_CTX"]
    head, _, tail = spec.partition(":")
    candidates = []
    for pi, p in enumerate(platforms):
        if head.isdigit() and int(head) != pi:
            continue
        if not head.isdigit() and head and head.lower() not in p.name.lower() and not any(
            head.lower() in d.name.lower() for d in p.get_devices()):
            continue
        devs = p.get_devices()
        if tail:
            if not tail.isdigit() or int(tail) >= len(devs):
                raise GridbenchError(f"device spec {spec!r}: platform {p.name!r} has {len(devs)} devices")
            devs = [devs[int(tail)]]
        candidates += devs
    if not candidates:
        names = ", ".join(f"{i}: {p.name}" for i, p in enumerate(platforms))
        raise GridbenchError(f"device spec {spec!r} matches no OpenCL device (platforms: {names})")
    return candidates[0]


@dataclass
class StageTimes:
    """Events per stage name; seconds come from the events' profiling counters."""
    events: dict[str, list[cl.Event]] = field(default_factory=dict)

    def add(self, stage: str, event: cl.Event) -> None:
        self.events.setdefault(stage, []).append(event)

    def seconds(self) -> dict[str, float]:
        out = {}
        for stage, evs in self.events.items():
            cl.wait_for_events(evs)
            out[stage] = sum((e.profile.end - e.profile.start) for e in evs) * 1e-9
        return out

    def launches(self) -> dict[str, int]:
        return {k: len(v) for k, v in self.events.items()}


class Kernels:
    """A built program whose kernels are created once and reused (`prog.fill_offsets`).

    pyopencl creates a new kernel object on every attribute access of a Program, which is
    costly and makes argument state per access; launches here always reuse one object."""

    def __init__(self, program: cl.Program):
        self.program = program
        self._kernels: dict[str, cl.Kernel] = {}

    def __getattr__(self, name: str) -> cl.Kernel:
        if name.startswith("_"):
            raise AttributeError(name)
        if name not in self._kernels:
            self._kernels[name] = cl.Kernel(self.program, name)
        return self._kernels[name]


class Device:
    """A context and in-order profiling queue on one device, with a program cache."""

    def __init__(self, spec: str | None = None):
        self.device = _pick(spec)
        self.platform = self.device.platform
        self.context = cl.Context([self.device])
        self.queue = cl.CommandQueue(self.context, properties=cl.command_queue_properties.PROFILING_ENABLE)
        self._programs: dict[str, Kernels] = {}

    @property
    def has_fp64(self) -> bool:
        return "cl_khr_fp64" in self.device.extensions

    def program(self, filename: str, defines: dict[str, object] | None = None) -> Kernels:
        source = (KERNELS / filename).read_text()
        opts = list(BASE_OPTIONS) + [f"-I{KERNELS}"]
        for k, v in sorted((defines or {}).items()):
            opts.append(f"-D{k}" if v is True else f"-D{k}={v}")
        headers = "".join((KERNELS / h).read_text() for h in sorted(os.listdir(KERNELS)) if h.endswith(".h"))
        key = hashlib.sha256((source + headers + " ".join(opts)).encode()).hexdigest()
        if key not in self._programs:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", cl.CompilerWarning)
                    self._programs[key] = Kernels(cl.Program(self.context, source).build(options=opts))
            except cl.RuntimeError as exc:
                raise GridbenchError(f"OpenCL build of kernels/{filename} failed with {opts}:\n{exc}") from None
        return self._programs[key]

    def launch(self, times: StageTimes | None, stage: str, kernel: cl.Kernel, global_size: int,
               local_size: int | None, *args) -> cl.Event:
        """Enqueue one 1D launch; the global size is rounded up to a multiple of the local size."""
        if local_size:
            global_size = ((global_size + local_size - 1) // local_size) * local_size
        kernel.set_args(*args)
        ev = cl.enqueue_nd_range_kernel(self.queue, kernel, (max(global_size, local_size or 1),),
                                        (local_size,) if local_size else None)
        if times is not None:
            times.add(stage, ev)
        return ev

    def buffer(self, nbytes_or_array, flags=cl.mem_flags.READ_WRITE) -> cl.Buffer:
        if isinstance(nbytes_or_array, np.ndarray):
            a = nbytes_or_array
            if a.nbytes == 0:
                a = np.zeros(1, a.dtype)
            return cl.Buffer(self.context, flags | cl.mem_flags.COPY_HOST_PTR, hostbuf=a)
        return cl.Buffer(self.context, flags, size=max(int(nbytes_or_array), 4))

    def zeros(self, n: int, dtype=np.uint32) -> cl.Buffer:
        buf = self.buffer(n * np.dtype(dtype).itemsize)
        cl.enqueue_fill_buffer(self.queue, buf, np.zeros(1, dtype), 0, max(n, 1) * np.dtype(dtype).itemsize)
        return buf

    def read(self, buf: cl.Buffer, n: int, dtype=np.uint32) -> np.ndarray:
        out = np.empty(n, dtype)
        if n:
            cl.enqueue_copy(self.queue, out, buf)
        return out

    def testbed(self) -> dict[str, str]:
        d, p = self.device, self.platform
        return {
            "cl_platform": p.name, "cl_platform_version": p.version,
            "cl_device": d.name, "cl_device_version": d.version, "cl_driver_version": d.driver_version,
            "cl_compute_units": str(d.max_compute_units),
            "pocl_settings": " ".join(f"{k}={v}" for k, v in sorted(os.environ.items())
                                      if k.startswith(("POCL_", "PYOPENCL_"))),
        }


@lru_cache(maxsize=None)
def default_device(spec: str | None = None) -> Device:
    return Device(spec)
