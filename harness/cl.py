"""OpenCL context, program cache and profiled launches.

The default device is PoCL's CPU device from `pocl-binary-distribution`, so a fresh machine needs
no system OpenCL; Intel's CPU runtime, when `make` installed it into the environment, is a second
one. Any platform/device can be chosen with a spec ("pocl", "intel", "nvidia", "amd", "gpu", an
index, "1:0", part of a name) in a config, on the command line or in PYOPENCL_CTX; a spec that
names nothing raises GridbenchError listing the devices there are.

Every timed stage is its own launch on one in-order profiling queue; `Launcher.launch` records
the event under the stage's stable name, and `StageTimes` sums the events of a stage from their
profiling counters (not host clocks). Programs are compiled from `kernels/` with explicit
defines and cached per (source, defines); a compile error raises GridbenchError with the log.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import sys
import warnings
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path


def _register_venv_icds() -> None:
    """Make the OpenCL runtimes installed in this virtual environment visible to the ICD loader.

    pyopencl's wheel bundles ocl-icd, patched to also load the `.icd` files beside it (PoCL's).
    Intel's CPU runtime from PyPI (`intel-opencl-rt`, installed by `make`) puts libintelocl.so in
    the environment's lib/, and its own .icd file names a conda build path, so we name the
    library in OCL_ICD_FILENAMES, which ocl-icd loads in addition to the vendors directory
    (/etc/OpenCL/vendors or OCL_ICD_VENDORS): system drivers (a GPU's) stay visible and nothing
    outside the environment is touched. The loader reads the variable at its first platform
    query, so this runs before anything asks for platforms."""
    lib = Path(sys.prefix) / "lib" / "libintelocl.so"
    if not lib.is_file():
        return
    names = [n for n in os.environ.get("OCL_ICD_FILENAMES", "").split(":") if n]
    if str(lib) not in names:
        os.environ["OCL_ICD_FILENAMES"] = ":".join([*names, str(lib)])


_register_venv_icds()

from harness import pocl_cpu  # noqa: E402

pocl_cpu.initialise_pocl()  # before anything asks for platforms, too

import numpy as np  # noqa: E402
import pyopencl as cl  # noqa: E402

from harness import KERNELS  # noqa: E402
from harness.errors import GridbenchError  # noqa: E402

BASE_OPTIONS = ("-cl-std=CL1.2",)

# pyopencl adds "-I <its package>/cl" to every build. Our kernels include none of its headers,
# and that path, inside each clone's .venv, would key PoCL's kernel cache to the clone
# (kernel_source says why the options must not name a path).
if isinstance(getattr(cl, "_DEFAULT_INCLUDE_OPTIONS", None), list):
    cl._DEFAULT_INCLUDE_OPTIONS.clear()

# Names a user types for a platform, matched against the platform's name and vendor. "intel" is
# Intel's own runtimes (CPU or GPU), not PoCL, whose device names also say Intel on an Intel CPU.
PLATFORM_ALIASES = {
    "pocl": ("portable computing language", "pocl"),
    "intel": ("intel(r) opencl", "intel(r) corporation"),
    "nvidia": ("nvidia",),
    "amd": ("amd accelerated parallel processing", "advanced micro devices", "amd"),
    "rusticl": ("rusticl",),
    "oclgrind": ("oclgrind",),
}
# Device simulators: chosen only by name, never for "gpu", "cpu" or the default, so that a
# simulator installed for the tests (Oclgrind, which reports itself as a GPU) does not stand in
# for a real device.
SIMULATORS = ("oclgrind",)
# Build options a platform needs beyond BASE_OPTIONS. Oclgrind 21.10 mis-executes optimised code:
# where clang vectorises scalar comparisons (the int3 fields of kernels/common.h's OverlapCells
# iterator) it stores each true lane as all ones, so the negation stays true and overlap_next never
# ends. Unoptimised code has no such compares and keeps every source access, which is what the
# simulator's checks are for. It also lacks llvm.experimental.noalias.scope.decl, which clang
# leaves where it inlines a function with `restrict` parameters or a struct result, and
# llvm.prefetch (kernels/trace_grid.h TR_PREFETCH): all are hints that never change what a correct
# kernel computes, and are defined away. TR_HI_BY_LANE works around a false uninitialised report
# of its checker on the 16-lane vectors' high halves (kernels/lanes.h TR_HI).
PLATFORM_OPTIONS = {
    "oclgrind": ("-cl-opt-disable", "-Drestrict=", "-Dalways_inline=", "-DTR_NO_PREFETCH", "-DTR_HI_BY_LANE")
}
TYPE_ALIASES = {"cpu": cl.device_type.CPU, "gpu": cl.device_type.GPU, "accelerator": cl.device_type.ACCELERATOR}


def _platforms() -> list:
    """Platforms with at least one device, a runtime listed twice (an .icd in the system and
    one in the environment) kept once."""
    try:
        platforms = cl.get_platforms()
    except cl.Error:
        platforms = []
    out, seen = [], set()
    for p in platforms:
        try:
            devs = p.get_devices()
        except cl.Error:
            continue
        key = (p.name, p.version, tuple(d.name for d in devs))
        if devs and key not in seen:
            seen.add(key)
            out.append(p)
    return out


def alias_of(platform) -> str:
    """The short name a user types for this platform ("pocl", "intel", ...), or its index form."""
    text = f"{platform.name} {platform.vendor}".lower()
    for alias, needles in PLATFORM_ALIASES.items():
        if any(n in text for n in needles):
            return alias
    return ""


def device_list() -> list[tuple[str, cl.Device]]:
    """(spec, device) for every device: spec is "P:D", with the alias in front where there is one."""
    out = []
    for pi, p in enumerate(_platforms()):
        alias = alias_of(p)
        for di, d in enumerate(p.get_devices()):
            out.append((f"{pi}:{di}" + (f" ({alias}{'' if di == 0 else f':{di}'})" if alias else ""), d))
    return out


def device_kind(d) -> str:
    """ "gpu", "cpu", "accelerator" or "other" (a device's type bits can carry DEFAULT beside them)."""
    for name, bit in (
        ("gpu", cl.device_type.GPU),
        ("cpu", cl.device_type.CPU),
        ("accelerator", cl.device_type.ACCELERATOR),
    ):
        if d.type & bit:
            return name
    return "other"


def describe_devices() -> str:
    lines = [f"  {spec}: {d.platform.name} / {d.name} ({device_kind(d)})" for spec, d in device_list()]
    return "\n".join(lines) or "  (none: is pocl-binary-distribution installed?)"


def _bad(spec: str, why: str) -> GridbenchError:
    return GridbenchError(
        f"OpenCL device {spec!r}: {why}; the devices here are (use an alias, "
        f"a platform index, P:D, cpu or gpu):\n{describe_devices()}"
    )


def _pick(spec: str | None):
    """The device a spec names. None: PYOPENCL_CTX if set, else PoCL (else the first device).

    A spec is `PLATFORM[:DEVICE]`: PLATFORM is an index, an alias (pocl, intel, nvidia, amd,
    rusticl, oclgrind), a device type (cpu, gpu: never a simulator) or any part of a platform or
    device name (case ignored); DEVICE is an index among that platform's devices (default 0)."""
    platforms = _platforms()
    if not platforms:
        raise GridbenchError("no OpenCL platform found (is pocl-binary-distribution installed in .venv?)")
    if spec is None:
        spec = os.environ.get("PYOPENCL_CTX") or None
        if spec is None:
            for p in platforms:
                if alias_of(p) == "pocl":
                    return p.get_devices()[0]
            real = [p for p in platforms if alias_of(p) not in SIMULATORS] or platforms
            return real[0].get_devices()[0]
        origin = f"PYOPENCL_CTX={spec!r}: "
    else:
        origin = ""
    text = spec.strip()
    if not text:
        raise _bad(spec, origin + "an empty name names no device")
    head, colon, tail = (s.strip() for s in text.partition(":"))
    if not head:
        raise _bad(spec, origin + "no platform before ':'")
    if colon and not tail.isdigit():
        raise _bad(spec, origin + f"after ':' comes a device index, not {tail!r}")
    key = head.lower()
    if head.isdigit():
        if int(head) >= len(platforms):
            raise _bad(spec, origin + f"there is no platform {head} ({len(platforms)} platforms)")
        devs = platforms[int(head)].get_devices()
    elif key in TYPE_ALIASES:
        devs = [
            d for p in platforms if alias_of(p) not in SIMULATORS for d in p.get_devices() if d.type & TYPE_ALIASES[key]
        ]
    elif key in PLATFORM_ALIASES:
        devs = [d for p in platforms if alias_of(p) == key for d in p.get_devices()]
    else:
        devs = [
            d
            for p in platforms
            for d in p.get_devices()
            if key in f"{p.name} {p.vendor}".lower() or key in d.name.lower()
        ]
    if not devs:
        extra = (
            " (make installs Intel's CPU runtime into .venv: run make test or make bootstrap)" if key == "intel" else ""
        )
        raise _bad(spec, origin + f"matches no OpenCL device{extra}")
    if colon:
        if int(tail) >= len(devs):
            raise _bad(spec, origin + f"{head!r} has {len(devs)} device(s), no device {tail}")
        return devs[int(tail)]
    return devs[0]


@dataclass(frozen=True)
class Tuning:
    """Launch shapes and kernel choices of one device, so that each implementation gets the
    project's fastest variant on it rather than PoCL's (`python -m harness.tune` measures them
    A/B in one process; the numbers behind each choice are in `TUNINGS`' comments).

    tri_wg: work-group of the build's data-parallel kernels (per triangle, scan chunks);
    fill_shape: FILLOFFSETS (work-items, 64-offset windows per item and round);
    trace_local: work-group of the trace and shading kernels;
    dda_packet: rays per work-item of the DDA walks (dda, robust) on every layout, the two-level
        grid's included (8: float8 lanes, 1: one ray; the two-level packet was measured on PoCL
        only, elsewhere it follows the one-level grids' choice);
    slice_packet: rays per packet of the slice walk when none is named (8 or 16)."""

    family: str
    tri_wg: int = 64
    fill_shape: tuple[int, int] = (8, 4)
    trace_local: int = 64
    dda_packet: int = 8
    slice_packet: int = 8


TUNINGS = {
    # PoCL vectorises across work-items only for groups of 8 or more and cannot vectorise the
    # walk, so the trace runs 8 rays per item in float8 lanes (the two-level grid's packet,
    # kernels/packet_two_level.h, likewise); it runs a group's items one after another, so
    # FILLOFFSETS uses 8 items. Measured: docs/RESULTS.md, "Tunings".
    "pocl-cpu": Tuning("pocl-cpu"),
    # Intel's CPU runtime vectorises implicitly, 16 work-items wide, and does it well for the
    # one-ray walk but badly for the explicit float8 packet and for the build's per-triangle loops
    # with atomics, which run faster unvectorised in groups of 8; FILLOFFSETS runs 16 items of 4
    # windows, the fastest shape `harness tune` found. Measured: docs/RESULTS.md, "Tunings".
    "intel-cpu": Tuning("intel-cpu", tri_wg=8, fill_shape=(16, 4), dda_packet=1, slice_packet=8),
    # A CPU runtime not measured here: the one-ray kernel, which any implicit vectoriser handles.
    "cpu": Tuning("cpu", dda_packet=1),
    # GPUs run one ray per work-item in wavefronts of 32-64 and want many items per group and
    # many candidate offsets per FILLOFFSETS round.
    "gpu": Tuning("gpu", tri_wg=128, fill_shape=(64, 16), trace_local=64, dda_packet=1, slice_packet=8),
}


def tuning_for(device) -> Tuning:
    """The tuning of a cl.Device, by its platform and type; GRIDBENCH_TUNING ("tri_wg=8,dda_packet=1")
    overrides single fields, for A/B runs."""
    kind = device_kind(device)
    alias = alias_of(device.platform)
    family = "gpu" if kind == "gpu" else (f"{alias}-cpu" if f"{alias}-cpu" in TUNINGS else "cpu")
    t = TUNINGS[family]
    over = os.environ.get("GRIDBENCH_TUNING", "").strip()
    return _overridden(t, over) if over else t


def _overridden(t: Tuning, over: str) -> Tuning:
    """`t` with the fields GRIDBENCH_TUNING=`over` sets (fill_shape as ITEMSxWINDOWS, the others one integer)."""
    fill_shape, sizes = t.fill_shape, {}
    for item in over.split(","):
        k, _, v = item.partition("=")
        k = k.strip()
        if k not in Tuning.__dataclass_fields__ or k == "family" or not v.strip():
            raise GridbenchError(
                f"GRIDBENCH_TUNING={over!r}: {item!r} is not FIELD=VALUE with FIELD one of "
                f"tri_wg, fill_shape, trace_local, dda_packet, slice_packet"
            )
        try:
            if k == "fill_shape":
                items, windows = (int(x) for x in v.split("x"))
                fill_shape = (items, windows)
            else:
                sizes[k] = int(v)
        except ValueError:
            raise GridbenchError(
                f"GRIDBENCH_TUNING={over!r}: {v!r} is not " + ("two numbers AxB" if k == "fill_shape" else "a number")
            ) from None
    return replace(t, family=f"{t.family}+env", fill_shape=fill_shape, **sizes)


_DIRECTIVE = re.compile(r'^[ \t]*#[ \t]*(ifdef|ifndef|if|elif|else|endif|include)\b(?:[ \t]*"([^"]+)")?[^\n]*$', re.M)
_GUARD = re.compile(r"\A(?:\s|/\*.*?\*/|//[^\n]*)*#[ \t]*ifndef[ \t]+(\w+)\s+#[ \t]*define[ \t]+\1\b", re.S)


_SOURCES: dict[tuple, dict[str, str]] = {}  # kernel_source's expansions by file, for one state of kernels/


def kernel_source(filename: str) -> str:
    """kernels/<filename> with its `#include "x.h"` lines replaced by the headers' text, with #line
    marks so that compiler messages name the header and line. One self-contained string means no -I
    path in the build options, so the OpenCL runtime's program cache (PoCL's kernel cache) is keyed
    by the kernels' text alone and serves every clone and worktree of the same kernels.

    An include is expanded where it stands, as the preprocessor would, except a guarded header
    already expanded earlier in the same #if branch (or outside it, before it): its guard is defined
    there, so the preprocessor would drop it too. `seen` holds those headers, one set per open #if.
    Every Device.program call asks for its source, so an expansion is kept until a file of
    kernels/ changes (its size or modification time)."""
    files = sorted((p.name, p.stat()) for p in KERNELS.iterdir())
    key = (str(KERNELS), tuple((name, st.st_mtime_ns, st.st_size) for name, st in files))
    if key not in _SOURCES:  # a changed kernel makes every kept expansion stale
        _SOURCES.clear()
        _SOURCES[key] = {}
    kept = _SOURCES[key]
    if filename not in kept:
        kept[filename] = _expand_kernel(filename)
    return kept[filename]


def _expand_kernel(filename: str) -> str:
    seen: list[set[str]] = [set()]

    def expand(name: str, depth: int) -> str:
        path = KERNELS / name
        if depth > 32 or not path.is_file():
            raise GridbenchError(f"kernels/{filename}: cannot include {name!r} (missing, or includes nested too deep)")
        text = path.read_text()
        directives = list(_DIRECTIVE.finditer(text))
        guard = _GUARD.match(text) is not None and directives[-1].group(1) == "endif"
        if guard:  # the guard's #ifndef and its closing #endif are no branch
            directives = directives[1:-1]
        includes = any(d.group(2) for d in directives)
        out, pos = [f'#line 1 "{name}"\n'], 0
        for d in directives:
            kind = d.group(1)
            line = text.count("\n", 0, d.end()) + 2  # the line after the directive, 1-based
            if kind in ("if", "ifdef", "ifndef"):
                seen.append(set(seen[-1]))
                continue
            if kind in ("elif", "else", "endif"):
                if len(seen) > 1:  # else unbalanced: left to the compiler, which names the line
                    seen[-1:] = [set(seen[-2])] if kind != "endif" else []
                if includes:  # a skipped branch skips the marks in it: mark where it may end
                    out += [text[pos : d.end()], f'\n#line {line} "{name}"']
                    pos = d.end()
            elif d.group(2):
                inc = d.group(2)
                body = "" if inc in seen[-1] else expand(inc, depth + 1)
                out += [text[pos : d.start()], body, f'\n#line {line} "{name}"']
                pos = d.end()
        out.append(text[pos:])
        if guard:
            seen[-1].add(name)
        return "".join(out)

    return expand(filename, 0)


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

    def __init__(self, spec: str | None = None, tuning: Tuning | None = None):
        self.spec = spec
        self.device = _pick(spec)
        self.platform = self.device.platform
        self.tuning = tuning or tuning_for(self.device)
        self.context = cl.Context([self.device])
        self.queue = cl.CommandQueue(self.context, properties=cl.command_queue_properties.PROFILING_ENABLE)
        self._programs: dict[str, Kernels] = {}
        self._warmed: set = set()

    def needs_warmup(self, key) -> bool:
        """True the first time `key` (a measurement's kernels and options) is asked about on this
        device, False after: PoCL compiles each (kernel, local size) at its first launch, so a
        timed measurement warms up once per device, not once per scene."""
        if key in self._warmed:
            return False
        self._warmed.add(key)
        return True

    @property
    def alias(self) -> str:
        """What a user types for this device's platform ("pocl", "intel", ...; "" if none)."""
        return alias_of(self.platform)

    @property
    def label(self) -> str:
        """A short name for tables and file names: the alias, else the platform's first word."""
        return self.alias or (self.platform.name.split() or ["device"])[0].lower()

    @property
    def kind(self) -> str:
        return device_kind(self.device)

    @property
    def has_fp64(self) -> bool:
        return "cl_khr_fp64" in self.device.extensions

    @property
    def programs(self) -> list[cl.Program]:
        """Every program built so far, in build order (what a run compiled, for its identity)."""
        return [k.program for k in self._programs.values()]

    def program(self, filename: str, defines: dict[str, object] | None = None) -> Kernels:
        source = kernel_source(filename)
        opts = [*BASE_OPTIONS, *PLATFORM_OPTIONS.get(self.alias, ())]
        for k, v in sorted((defines or {}).items()):
            opts.append(f"-D{k}" if v is True else f"-D{k}={v}")
        key = hashlib.sha256((source + " ".join(opts)).encode()).hexdigest()
        if key not in self._programs:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", cl.CompilerWarning)
                    program = cl.Program(self.context, source)
                    build = lambda: program.build(options=opts)  # noqa: E731
                    self._programs[key] = Kernels(pocl_cpu.as_known_cpu(build) if self.alias == "pocl" else build())
            except cl.RuntimeError as exc:
                hint = pocl_cpu.unknown_cpu_hint(str(exc))
                raise GridbenchError(
                    f"OpenCL build of kernels/{filename} failed with {opts}:\n{exc}" + (f"\n{hint}" if hint else "")
                ) from None
        return self._programs[key]

    def launch(
        self, times: StageTimes | None, stage: str, kernel: cl.Kernel, global_size: int, local_size: int | None, *args
    ) -> cl.Event:
        """Enqueue one 1D launch; the global size is rounded up to a multiple of the local size."""
        if local_size:
            global_size = ((global_size + local_size - 1) // local_size) * local_size
        kernel.set_args(*args)
        ev = cl.enqueue_nd_range_kernel(
            self.queue, kernel, (max(global_size, local_size or 1),), (local_size,) if local_size else None
        )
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

    def buffer_from_chunks(self, nbytes: int, chunks, flags=cl.mem_flags.READ_WRITE) -> cl.Buffer:
        """A buffer of `nbytes` filled from `chunks`, (byte offset, array) pairs copied in one at a
        time: the host holds one chunk beside the buffer, not a second copy of the whole array."""
        buf = self.buffer(nbytes, flags)
        for offset, a in chunks:
            if a.nbytes:
                cl.enqueue_copy(self.queue, buf, np.ascontiguousarray(a), dst_offset=int(offset), is_blocking=True)
        return buf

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
            "cl_platform": p.name,
            "cl_platform_version": p.version,
            "cl_device": d.name,
            "cl_device_version": d.version,
            "cl_driver_version": d.driver_version,
            "cl_compute_units": str(d.max_compute_units),
            "cl_device_label": self.label,
            "cl_tuning": self.tuning.family,
            "cl_tuning_fields": " ".join(
                f"{k}={v}" for k, v in dataclasses.asdict(self.tuning).items() if k != "family"
            ),
            # The device's own SIMD width for float (16 under AVX-512, 8 under AVX2 on CPU devices):
            # the ISA our kernels were compiled for, beside Embree's in the testbed.
            "cl_native_float_lanes": str(d.native_vector_width_float),
            "pocl_settings": " ".join(
                f"{k}={v}" for k, v in sorted(os.environ.items()) if k.startswith(("POCL_", "PYOPENCL_"))
            ),
        }


@cache
def default_device(spec: str | None = None) -> Device:
    return Device(spec)
