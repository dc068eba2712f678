// `feeler <verb>`: thin front ends over the library; each verb is in its own
// file (verb.h lists them).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <vector>

#include "verb.h"

// After a C library header: <features.h> defines __GLIBC__.
#if defined(__GLIBC__)
#include <malloc.h>
#endif
#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

namespace {

// Ends the process after a verb: the output flushed, the memory still held
// (the verb's maps, the libraries' static objects) left to the OS instead of
// freed object by object. With AddressSanitizer the exit is the normal one:
// its leak check runs there.
int Exit(int code) {
#if defined(__SANITIZE_ADDRESS__)
  return code;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
  return code;
#endif
#endif
  std::cout.flush();
  std::cerr.flush();
  std::fflush(nullptr);
  std::_Exit(code);
}

#if defined(__GLIBC__) && defined(__linux__)
// One heap for every thread, its address range reserved now and backed by
// transparent huge pages where the kernel gives them to a process that asks
// (THP "madvise", Debian's default). A first write to a 4 KB page costs
// ~10 us on a virtual machine (a 2 MB page ~0.1 ms). A short reconstruct
// touched ~1 000 heap pages for the first time (the octree's nodes, the voxel
// table, the log's read-ahead); the batch on a 1 h log touches its 1.35 GB
// peak once, ~320 000 pages, ~3 s of faults. The threads' own arenas
// (mmap'd, outside this range) would fault page by page; with one arena the
// threads share its lock instead (the allocations are few and short).
//
// Only the address range is reserved: pages count in the resident set once
// touched, a 2 MB page at a time. kSmall, which holds a short reconstruct,
// comes first; only if it came from the program break (glibc's heap, not a
// sanitizer's allocator, which would poison the shadow of all kLarge at the
// free) is the reserve extended to kLarge (virtual, so its size costs
// nothing by itself under the kernel's default heuristic overcommit; where
// the system refuses that much address space, kSmall stays). Under strict
// overcommit (vm.overcommit_memory 2) a reserve counts against the commit
// limit for the whole run, so there it stays at kSmall. Where the kernel has
// no huge pages the madvise fails and nothing changes.
constexpr std::size_t kLarge = std::size_t{1536} << 20;
constexpr std::size_t kSmall = std::size_t{64} << 20;
// Above kLarge, so the freed reserve stays at the top of the heap untrimmed
// (mallopt takes an int: 2 GiB - 1 at most).
constexpr int kTrimThreshold = 0x7fffffff;

// vm.overcommit_memory is 2 (or unreadable: then assume the strict mode).
bool StrictOvercommit() {
  std::FILE* f = std::fopen("/proc/sys/vm/overcommit_memory", "r");
  if (f == nullptr) return true;
  int mode = 2;
  if (std::fscanf(f, "%d", &mode) != 1) mode = 2;
  std::fclose(f);
  return mode == 2;
}

void HugePageHeap() {
  constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;
  mallopt(M_ARENA_MAX, 1);
  const auto first = reinterpret_cast<std::uintptr_t>(sbrk(0));
  void* block = std::malloc(kSmall);  // sbrk: M_MMAP_MAX is 0
  if (block == nullptr) return;
  const bool from_break = reinterpret_cast<std::uintptr_t>(sbrk(0)) != first;
  std::free(block);  // back to the top: below M_TRIM_THRESHOLD, not trimmed
  if (from_break && !StrictOvercommit()) {
    block = std::malloc(kLarge);  // extends the top chunk by the difference
    if (block != nullptr) std::free(block);
  }
  const auto last = reinterpret_cast<std::uintptr_t>(sbrk(0));
  const std::uintptr_t begin = (first + kHuge - 1) & ~(kHuge - 1);
  const std::uintptr_t end = last & ~(kHuge - 1);
#ifdef MADV_HUGEPAGE
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#endif
}
#endif

}  // namespace

int main(int argc, char** argv) {
  using namespace feeler::cli;
  // Large buffers from the heap, not mmap: the batch solve frees and
  // allocates buffers above glibc's mmap threshold (at most 32 MB) at every
  // iteration, cholmod's transposed copy of JᵀJ among them (44 + 88 MB on
  // the 1 h pool_wall, 10 times), and each came back as fresh pages, faulted
  // in and zeroed again (711 000 minor faults, 5.2 s of system time). With
  // the trim threshold above them the freed pages are reused (404 000
  // faults, 2.9-3.3 s; the same estimates; peak 1.39 -> 1.41 GB). A
  // process-wide policy, so it is the program's choice, not the library's.
#if defined(__GLIBC__) && defined(__linux__)
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, kTrimThreshold);
  HugePageHeap();
#elif defined(__GLIBC__)
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
#endif
  CLI::App app{"feeler: wall mapping by touch with an active antenna"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "feeler 0.1.0");

  const std::vector<Verb> verbs = {
      AddConvertVerb(app),     AddDecodeVerb(app),   AddSimulateVerb(app),
      AddReconstructVerb(app), AddIdentifyVerb(app), AddExciteVerb(app),
      AddCampaignVerb(app),    AddDiagnoseVerb(app),
  };

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitBadInput;
  }
  try {
    for (const Verb& verb : verbs)
      if (verb.command->parsed()) return Exit(verb.run());
  } catch (const std::exception& e) {
    return Fail(std::string("internal error: ") + e.what(), kExitFailed);
  }
  return 0;
}
