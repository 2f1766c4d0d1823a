"""PoCL 3.0 on CPUs newer than its LLVM: PoCL shown a CPU it can compile for.

The only PoCL on PyPI (3.0-rc2, bundled with pyopencl's wheel, with LLVM 14) names the host CPU
with LLVM 14's detection, which knows AMD families up to 25 (Zen 3 and 4: "znver3") and answers
"generic" for a later one (Zen 5 is family 26); clang rejects "generic" as a target CPU, so on
such a machine no kernel builds. PoCL names the CPU when it initialises its devices and picks its
kernel library from the CPU's features at each program build. On such a CPU both run with the
CPU shown as family 25 without AVX-512 (module `gridbench_cpuid`, reference_cpu/cpu_identity.cpp,
through Linux's CPUID faulting), so PoCL compiles for znver3 (AVX2, which the CPU implements) with
its AVX2 kernel library: `initialise_pocl` initialises the bundled PoCL's devices before the first
platform query (through PoCL's own entry points, so that the other runtimes, which the ICD loader
initialises at that query, see the CPU as it is), and `as_known_cpu` wraps PoCL's builds. Where
it is not needed (an Intel CPU, an AMD CPU LLVM 14 knows, another OS) nothing is done; where it is
needed and cannot be done, `unknown_cpu_hint` explains the build error that follows.
"""

from __future__ import annotations

import ctypes
import importlib.util
import platform
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

LAST_KNOWN_AMD_FAMILY = 25  # the newest AMD family LLVM 14 names (znver3)
CPUINFO = Path("/proc/cpuinfo")
CL_DEVICE_TYPE_ALL = 0xFFFFFFFF
DISPATCH_GET_DEVICE_IDS = 2  # clGetDeviceIDs's slot in the ICD dispatch table (cl_icd.h)


def amd_family(cpuinfo: str | None = None) -> int | None:
    """The CPU family of an AMD x86-64 host from /proc/cpuinfo, None for any other CPU or OS."""
    if cpuinfo is None:
        if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
            return None
        try:
            cpuinfo = CPUINFO.read_text(errors="replace")
        except OSError:
            return None
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            break  # the first processor's block is enough
        key, _, value = line.partition(":")
        fields[key.strip()] = value.strip()
    if fields.get("vendor_id") != "AuthenticAMD":
        return None
    try:
        return int(fields["cpu family"])
    except (KeyError, ValueError):
        return None


def needs_known_cpu(family: int | None) -> bool:
    return family is not None and family > LAST_KNOWN_AMD_FAMILY


_shown_family: int | None = None  # the family PoCL's devices were shown; None: the CPU as it is
_initialised = False


def _cpuid_module():
    """gridbench_cpuid (reference_cpu/cpu_identity.cpp), None where it is not built."""
    try:
        import gridbench_cpuid
    except ImportError:
        return None
    return gridbench_cpuid


def bundled_pocl() -> Path | None:
    """The PoCL library pyopencl's wheel bundles (named by the pocl.icd beside it), found without
    importing pyopencl."""
    spec = importlib.util.find_spec("pyopencl")
    if spec is None or spec.origin is None:
        return None
    libs = Path(spec.origin).parent / ".libs"
    try:
        name = (libs / "pocl.icd").read_text().strip()
    except OSError:
        return None
    lib = libs / name
    return lib if name and lib.is_file() else None


def _initialise_devices(lib: Path) -> bool:
    """PoCL's platform and device query, called in PoCL itself (its ICD entry point and its
    dispatch table): the devices initialise now, and the ICD loader later loads the same library."""
    try:
        pocl = ctypes.CDLL(str(lib))
        platform_id, n = ctypes.c_void_p(), ctypes.c_uint(0)
        if pocl.POclIcdGetPlatformIDsKHR(1, ctypes.byref(platform_id), ctypes.byref(n)) != 0 or not n.value:
            return False
        table = ctypes.cast(
            ctypes.cast(platform_id, ctypes.POINTER(ctypes.c_void_p))[0], ctypes.POINTER(ctypes.c_void_p)
        )
        get_device_ids = ctypes.CFUNCTYPE(
            ctypes.c_int,
            ctypes.c_void_p,
            ctypes.c_uint64,
            ctypes.c_uint,
            ctypes.c_void_p,
            ctypes.POINTER(ctypes.c_uint),
        )(table[DISPATCH_GET_DEVICE_IDS])
        devices = ctypes.c_uint(0)
        return get_device_ids(platform_id, CL_DEVICE_TYPE_ALL, 0, None, ctypes.byref(devices)) == 0
    except (OSError, AttributeError):
        return False


def initialise_pocl(family: int | None = None) -> None:
    """Before the process's first platform query: the bundled PoCL's devices initialised with the
    CPU shown as `family` without AVX-512; by default only on a CPU LLVM 14 does not know, shown
    as the last family it knows. Once per process; later calls do nothing."""
    global _initialised, _shown_family
    if _initialised:
        return
    _initialised = True
    if family is None:
        if not needs_known_cpu(amd_family()):
            return
        family = LAST_KNOWN_AMD_FAMILY
    module, lib = _cpuid_module(), bundled_pocl()
    if module is None or lib is None or not module.begin(family):
        return
    try:
        if _initialise_devices(lib):
            _shown_family = family
    finally:
        module.end()


def shown_family() -> int | None:
    """The family PoCL's devices were shown, None where they saw the CPU as it is."""
    return _shown_family


def as_known_cpu(step: Callable[[], T]) -> T:
    """`step()` (a PoCL program build), with the CPU shown as PoCL's devices were shown it."""
    module = _cpuid_module() if _shown_family is not None else None
    if module is None or not module.begin(_shown_family):
        return step()
    try:
        return step()
    finally:
        module.end()


def unknown_cpu_hint(log: str) -> str:
    """What to add to a build log that says PoCL named the CPU "generic", else ""."""
    if "unknown target CPU 'generic'" not in log:
        return ""
    why = (
        f"this AMD CPU (family {amd_family()}) is newer than the LLVM 14 inside PoCL 3.0, which names "
        "it 'generic', a CPU clang cannot compile for"
    )
    if _shown_family is None:
        why += (
            "; showing PoCL a known family needs the module gridbench_cpuid (make bootstrap) and "
            "Linux's CPUID faulting (arch_prctl ARCH_SET_CPUID), and one of them is missing here"
        )
    return f"{why}. Another OpenCL device runs the suite meanwhile: --device intel (make installs Intel's CPU runtime)."
