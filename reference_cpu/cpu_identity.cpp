// Module gridbench_cpuid: the CPU as PoCL 3.0's device detection is shown it (harness/pocl_cpu.py).
//
// PoCL 3.0 names the host CPU with its LLVM 14's getHostCPUName, which knows AMD families up to
// 25 (Zen 3/4, "znver3") and answers "generic" for a later one (Zen 5 is family 26); clang then
// rejects "generic" as a target CPU and no kernel builds. Linux's CPUID faulting (arch_prctl
// ARCH_SET_CPUID) makes the CPUID instruction of this thread, and of threads it starts, raise
// SIGSEGV; the handler below executes the real CPUID and, while the presentation is on, reports
// the family as 25 and no AVX-512, so that PoCL compiles for znver3 (AVX2, a subset of what the
// CPU implements) with its AVX2 kernel library. It is on only while PoCL initialises its devices
// and while it builds a program (when it picks the kernel library); every other SIGSEGV goes to
// the handler that was there before. Each start puts the handler back in front of any installed
// since (another runtime's crash handler), since a CPUID fault it saw first would end the process.
#include <nanobind/nanobind.h>

#if defined(__linux__) && defined(__x86_64__)
#include <cpuid.h>
#include <signal.h>
#include <sys/syscall.h>
#include <ucontext.h>
#include <unistd.h>

#include <atomic>
#include <cstring>

namespace {

constexpr int ARCH_GET_CPUID = 0x1011;
constexpr int ARCH_SET_CPUID = 0x1012;

struct sigaction previous;            // the handler ours was installed over
std::atomic<bool> stepped_aside{false};  // a SIGSEGV other than CPUID's went to `previous`
std::atomic<unsigned> shown_family{0};  // the family to report while `showing` is non-zero
std::atomic<int> showing{0};            // threads between begin and end

long set_cpuid_allowed(int allowed) { return syscall(SYS_arch_prctl, ARCH_SET_CPUID, allowed); }

// Leaf 1 EAX holds the family as base (bits 8-11) plus extended (bits 20-27) when the base is 15.
unsigned with_family(unsigned eax, unsigned family) {
  eax &= ~((0xFFu << 20) | (0xFu << 8));
  if (family >= 15) return eax | (15u << 8) | ((family - 15) << 20);
  return eax | (family << 8);
}

// Leaf 7 sub-leaf 0: the AVX-512 feature bits of EBX (F DQ IFMA PF ER CD BW VL), ECX (VBMI
// VBMI2 VNNI BITALG VPOPCNTDQ) and EDX (4VNNIW 4FMAPS VP2INTERSECT FP16); sub-leaf 1 EAX: BF16.
constexpr unsigned AVX512_EBX = (1u << 16) | (1u << 17) | (1u << 21) | (1u << 26) | (1u << 27) | (1u << 28) |
                                (1u << 30) | (1u << 31);
constexpr unsigned AVX512_ECX = (1u << 1) | (1u << 6) | (1u << 11) | (1u << 12) | (1u << 14);
constexpr unsigned AVX512_EDX = (1u << 2) | (1u << 3) | (1u << 8) | (1u << 23);

void present(unsigned leaf, unsigned sub, unsigned &a, unsigned &b, unsigned &c, unsigned &d) {
  if (showing.load() <= 0) return;
  unsigned family = shown_family.load();
  if (leaf == 1 || leaf == 0x80000001u) a = with_family(a, family);
  if (leaf == 7 && sub == 0) {
    b &= ~AVX512_EBX;
    c &= ~AVX512_ECX;
    d &= ~AVX512_EDX;
  }
  if (leaf == 7 && sub == 1) a &= ~(1u << 5);
}

void on_segv(int sig, siginfo_t *info, void *context) {
  auto *uc = static_cast<ucontext_t *>(context);
  greg_t *r = uc->uc_mcontext.gregs;
  // A faulting CPUID is a general-protection fault (si_code SI_KERNEL) at the instruction 0F A2;
  // a page fault carries the bad address instead, so the instruction bytes are read only here.
  const auto *ip = reinterpret_cast<const unsigned char *>(r[REG_RIP]);
  if (info->si_code == SI_KERNEL && ip[0] == 0x0F && ip[1] == 0xA2) {
    unsigned leaf = static_cast<unsigned>(r[REG_RAX]), sub = static_cast<unsigned>(r[REG_RCX]);
    unsigned a, b, c, d;
    set_cpuid_allowed(1);
    __cpuid_count(leaf, sub, a, b, c, d);
    set_cpuid_allowed(0);
    present(leaf, sub, a, b, c, d);
    r[REG_RAX] = a;
    r[REG_RBX] = b;
    r[REG_RCX] = c;
    r[REG_RDX] = d;
    r[REG_RIP] += 2;
    return;
  }
  // Any other SIGSEGV: step aside for the handler ours was installed over. A fault re-executes
  // under it on return; a sent signal (si_code <= 0) is sent again, pending until then. A
  // handler that puts back what it saw (LLVM's) may hand the fault back: then the default ends it.
  if (stepped_aside.exchange(true)) {
    struct sigaction fallback;
    std::memset(&fallback, 0, sizeof fallback);
    fallback.sa_handler = SIG_DFL;
    sigaction(SIGSEGV, &fallback, nullptr);
  } else {
    sigaction(SIGSEGV, &previous, nullptr);
  }
  if (info->si_code <= 0) raise(sig);
}

bool ours_is_installed() {
  struct sigaction current;
  return sigaction(SIGSEGV, nullptr, &current) == 0 && (current.sa_flags & SA_SIGINFO) &&
         current.sa_sigaction == on_segv;
}

// Puts the handler in front, over whatever is there now: another runtime loaded later (Intel's
// OpenCL runtime's LLVM installs its crash handler when it initialises) may have put its own in
// front of ours, and a CPUID it saw fault would be a crash to it.
bool install() {
  if (ours_is_installed()) return true;
  struct sigaction sa;
  std::memset(&sa, 0, sizeof sa);
  sa.sa_sigaction = on_segv;
  sa.sa_flags = SA_SIGINFO | SA_ONSTACK;
  sigemptyset(&sa.sa_mask);
  return sigaction(SIGSEGV, &sa, &previous) == 0;
}

// Starts presenting `family` without AVX-512 to this thread's CPUID; false where the kernel
// offers no CPUID faulting (then nothing is changed). Calls from several threads may overlap.
bool begin(unsigned family) {
  if (syscall(SYS_arch_prctl, ARCH_GET_CPUID, 0) < 0) return false;
  if (!install()) return false;
  shown_family.store(family);
  showing.fetch_add(1);
  if (set_cpuid_allowed(0) != 0) {
    showing.fetch_sub(1);
    return false;
  }
  return true;
}

// Ends it: this thread's CPUID executes natively again, and threads started meanwhile (which
// inherited the faulting) get the real answers through the handler, which stays installed.
void end() {
  set_cpuid_allowed(1);
  showing.fetch_sub(1);
}

// The CPUID answer (EAX, EBX, ECX, EDX) as this thread is shown it: the tests' probe.
nanobind::tuple cpuid(unsigned leaf, unsigned sub) {
  unsigned a, b, c, d;
  __cpuid_count(leaf, sub, a, b, c, d);
  return nanobind::make_tuple(a, b, c, d);
}

}  // namespace

NB_MODULE(gridbench_cpuid, m) {
  m.def("begin", &begin, nanobind::arg("family"));
  m.def("end", &end);
  m.def("cpuid", &cpuid, nanobind::arg("leaf"), nanobind::arg("sub") = 0);
}

#else
NB_MODULE(gridbench_cpuid, m) {
  m.def("begin", [](unsigned) { return false; }, nanobind::arg("family"));
  m.def("end", []() {});
  m.def("cpuid", [](unsigned, unsigned) { return nanobind::make_tuple(0, 0, 0, 0); }, nanobind::arg("leaf"),
        nanobind::arg("sub") = 0);
}
#endif
