// The Ceres side of the library (the batch smoother, the sliding window and
// its marginalization, the calibration, the factor checks, and ident's
// Ceres fits) is a module of its own, libfeeler_solver.so, loaded on the
// first call into it: Ceres and what it pulls in (glog, gflags, SuiteSparse,
// METIS, LAPACK, BLAS; ≈ 19 shared libraries, ≈ 8 ms of loading and
// relocation) are then paid only by the processes that solve, not by
// `feeler reconstruct` with the motion capture's poses, `simulate`,
// `decode`, `--help`. libfeeler holds a stub of the same name for every
// function the module defines (generated from its objects by
// cmake/FeelerSolverStubs.cmake): the first call through any stub loads the
// module and points every stub at the module's function, so callers, tests
// and the public headers see one library. A static build, or another CPU
// than x86-64, compiles the module's sources into libfeeler instead.
#ifdef FEELER_SOLVER_MODULE_FILE
#include <dlfcn.h>

#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <string>

#include "common/load_module.h"

extern "C" {
// cmake/FeelerSolverStubs.cmake: the functions' names and the stubs' slots.
extern const int feeler_solver_symbol_count __attribute__((visibility("hidden")));
extern const char* const feeler_solver_symbols[] __attribute__((visibility("hidden")));
extern void* feeler_solver_slots[] __attribute__((visibility("hidden")));

// Called by a stub's first jump (with the caller's arguments saved): loads
// the module once, fills every slot, returns the address of symbol `index`.
// A module that cannot be loaded is an installation fault that no caller
// can handle (the stub has no error path): the process stops, naming the
// file and the loader's reason.
__attribute__((visibility("hidden"))) void* feeler_solver_resolve(long index) {
  static std::once_flag once;
  std::call_once(once, [] {
    std::string error;
    void* handle =
        feeler::common::internal::LoadModule(FEELER_SOLVER_MODULE_FILE, &error);
    if (handle == nullptr) {
      std::fprintf(stderr, "feeler: the solver module: %s\n", error.c_str());
      std::abort();
    }
    for (int i = 0; i < feeler_solver_symbol_count; ++i) {
      void* address = dlsym(handle, feeler_solver_symbols[i]);
      if (address == nullptr) {
        std::fprintf(stderr, "feeler: the solver module %s has no %s\n",
                     FEELER_SOLVER_MODULE_FILE, feeler_solver_symbols[i]);
        std::abort();
      }
      __atomic_store_n(&feeler_solver_slots[i], address, __ATOMIC_RELEASE);
    }
  });
  return __atomic_load_n(&feeler_solver_slots[index], __ATOMIC_ACQUIRE);
}
}
#endif
