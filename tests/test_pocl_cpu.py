"""PoCL shown a CPU its LLVM 14 knows: the detection of the CPUs that need it, the CPUID
presentation of gridbench_cpuid and, forced on whatever x86 host runs the tests, the whole path
(PoCL initialised in the presentation, the other runtimes outside it, PoCL's builds inside it)."""

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from harness import pocl_cpu

ROOT = Path(__file__).resolve().parent.parent
gridbench_cpuid = pytest.importorskip("gridbench_cpuid")

ZEN5 = "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 26\nmodel\t\t: 2\n\nprocessor\t: 1\n"
ZEN3 = "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 1\n"
XEON = "processor\t: 0\nvendor_id\t: GenuineIntel\ncpu family\t: 6\nmodel\t\t: 207\n"
AVX2, AVX512F = 1 << 5, 1 << 16  # leaf 7 sub-leaf 0, EBX


# The family in CPUID leaf 1's EAX: the base, plus the extended family where the base is 15. One
# text for the tests here and the probe scripts below, which run in processes of their own.
FAMILY_OF = """
def family_of(eax):
    base, extended = (eax >> 8) & 0xF, (eax >> 20) & 0xFF
    return base + extended if base == 15 else base
"""
_scope: dict = {}
exec(FAMILY_OF, _scope)
family_of = _scope["family_of"]


@pytest.mark.parametrize(
    "cpuinfo, family, needed",
    [
        (ZEN5, 26, True),
        (ZEN3, 25, False),
        (XEON, None, False),
        ("processor\t: 0\nvendor_id\t: AuthenticAMD\n", None, False),  # no family field
        ("processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: ?\n", None, False),
        ("", None, False),
        ("\nvendor_id\t: AuthenticAMD\ncpu family\t: 26\n", None, False),  # only the first block
    ],
)
def test_which_cpus_need_a_known_family(cpuinfo, family, needed):
    assert pocl_cpu.amd_family(cpuinfo) == family
    assert pocl_cpu.needs_known_cpu(family) is needed


def test_the_build_error_of_an_unknown_cpu_is_explained():
    hint = pocl_cpu.unknown_cpu_hint("error: unknown target CPU 'generic'\nnote: valid target CPU values are: ...")
    assert "LLVM 14" in hint and "--device intel" in hint
    assert pocl_cpu.unknown_cpu_hint("error: use of undeclared identifier 'x'") == ""


def test_the_bundled_pocl_is_found_without_importing_pyopencl():
    lib = pocl_cpu.bundled_pocl()
    assert lib is not None and lib.is_file() and "pocl" in lib.name


def present_or_skip(family: int) -> None:
    if not gridbench_cpuid.begin(family):
        pytest.skip("this kernel or CPU offers no CPUID faulting")


@pytest.mark.parametrize("family", [25, 6])
def test_cpuid_is_shown_the_family_without_avx512_only_in_the_window(family):
    leaf1, leaf7 = gridbench_cpuid.cpuid(1), gridbench_cpuid.cpuid(7, 0)
    present_or_skip(family)
    try:
        shown1, shown7 = gridbench_cpuid.cpuid(1), gridbench_cpuid.cpuid(7, 0)
        vendor = gridbench_cpuid.cpuid(0)
    finally:
        gridbench_cpuid.end()
    assert family_of(shown1[0]) == family
    assert shown1[0] & 0xF00FF == leaf1[0] & 0xF00FF  # stepping and model kept
    assert shown1[1:] == leaf1[1:]
    assert shown7[1] & AVX512F == 0 and shown7[1] & AVX2 == leaf7[1] & AVX2  # AVX-512 hidden, AVX2 kept
    assert shown7[1] & ~leaf7[1] == 0  # nothing added
    assert vendor == gridbench_cpuid.cpuid(0)  # other leaves pass through
    assert (gridbench_cpuid.cpuid(1), gridbench_cpuid.cpuid(7, 0)) == (leaf1, leaf7)  # and it ends


HANDLERS = (
    FAMILY_OF
    + """
import ctypes, faulthandler, sys
import gridbench_cpuid
assert gridbench_cpuid.begin(25)
gridbench_cpuid.end()
faulthandler.enable()  # a SIGSEGV handler installed over ours, as another runtime's would be
assert gridbench_cpuid.begin(25)
eax = gridbench_cpuid.cpuid(1)[0]
gridbench_cpuid.end()
print("family", family_of(eax), flush=True)
if sys.argv[1] == "crash":
    ctypes.string_at(0)
"""
)


def test_a_handler_installed_later_neither_sees_cpuid_faults_nor_misses_crashes():
    """A SIGSEGV handler installed after ours (Intel's runtime installs its LLVM's) is put behind
    it at the next start, and a real crash still reaches that handler and ends the process."""
    present_or_skip(25)
    gridbench_cpuid.end()
    runs = {
        mode: subprocess.run([sys.executable, "-c", HANDLERS, mode], capture_output=True, text=True, timeout=60)
        for mode in ("cpuid", "crash")
    }
    assert runs["cpuid"].returncode == 0 and runs["cpuid"].stdout.split() == ["family", "25"], runs["cpuid"].stderr
    crash = runs["crash"]
    assert crash.stdout.split() == ["family", "25"] and crash.returncode == -signal.SIGSEGV, crash.stderr
    assert "Fatal Python error: Segmentation fault" in crash.stderr  # faulthandler saw the crash


PROBE = (
    FAMILY_OF
    + """
import json, sys
import numpy as np
import gridbench_cpuid
from harness import pocl_cpu
family = family_of(gridbench_cpuid.cpuid(1)[0])
if sys.argv[1] == "bare":  # the runtimes as a process without the presentation sees them
    pocl_cpu._initialised = True
    from harness import cl
    widths = {cl.alias_of(d.platform): d.native_vector_width_float for _, d in cl.device_list()}
    print(json.dumps({"shown": pocl_cpu.shown_family(), "widths": widths}))
    sys.exit()
# The host's own family where PoCL's LLVM knows it (so only AVX-512 is hidden), else the default's.
asked = pocl_cpu.LAST_KNOWN_AMD_FAMILY if pocl_cpu.needs_known_cpu(family) else family
pocl_cpu.initialise_pocl(asked)
from harness import cl
from harness.grids.build import build_grid
from harness.scenes.mesh import Mesh
from harness.trace.oracle import EmbreeOracle
from harness.trace.rays import Rays
from harness.trace.tracer import GridTracer
rng = np.random.default_rng(3)
tri = rng.uniform(-1, 1, (500, 1, 3)) + rng.normal(scale=0.1, size=(500, 3, 3))
mesh = Mesh.checked("soup", tri.reshape(-1, 3), np.arange(1500).reshape(-1, 3))
rays = Rays.checked(np.tile(np.float32([0, 0, -4]), (4096, 1)), rng.normal(size=(4096, 3)) * [0.3, 0.3, 1] + [0, 0, 2])
if "intel" in {cl.alias_of(d.platform) for _, d in cl.device_list()}:  # its LLVM's crash handler goes in front
    cl.Device("intel").program("trace.cl", {"LAYOUT_RANK": True, "TRAVERSAL_DDA": True, "INTERSECT_MT": True})
dev = cl.Device("pocl")
hits = GridTracer(dev, mesh, build_grid(dev, mesh, "compressed").grid).trace(rays)
ref = EmbreeOracle(mesh).trace(rays, threads=1)
widths = {cl.alias_of(d.platform): d.native_vector_width_float for _, d in cl.device_list()}
print(json.dumps({"shown": pocl_cpu.shown_family(), "asked": asked, "widths": widths,
                  "prim_equal": float(np.mean(hits.prim == ref.prim)), "hits": int((ref.prim >= 0).sum())}))
"""
)


def run_probe(mode: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, mode], cwd=ROOT, capture_output=True, text=True, timeout=240, check=False
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_pocl_shown_no_avx512_builds_traces_and_leaves_the_other_runtimes_alone():
    """The path a Zen 5 takes, forced elsewhere with the host's own family: PoCL initialised in the
    presentation compiles for AVX2 at most (8 float lanes), builds and traces as Embree does,
    after Intel's runtime has built a program (it installs its own SIGSEGV handler), and a runtime
    the ICD loader initialises after it sees the CPU as in a process without it."""
    present_or_skip(25)
    gridbench_cpuid.end()
    bare, shown = run_probe("bare"), run_probe("shown")
    assert bare["shown"] is None
    assert shown["shown"] == shown["asked"]
    assert shown["widths"]["pocl"] <= 8
    assert {k: v for k, v in shown["widths"].items() if k != "pocl"} == {
        k: v for k, v in bare["widths"].items() if k != "pocl"
    }
    assert shown["hits"] > 100 and shown["prim_equal"] >= 0.999
