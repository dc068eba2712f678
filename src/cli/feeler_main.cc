// `feeler <verb>`: thin front ends over the library; each verb is in its own
// file (verb.h lists them).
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
#if defined(__GLIBC__)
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
