// Internal: the library's own modules, shared objects built and installed
// beside it (libfeeler_bag.so, libfeeler_surface.so, libfeeler_solver.so) and
// loaded on first use,
// so that a process that does not need their dependencies does not pay for
// loading them.
#pragma once

#include <string>

namespace feeler::common::internal {

/// Loads `file` (found beside the library, else on the loader's search path;
/// never unloaded) and returns the address of its function `entry`; null
/// with `*error` naming the file and the reason.
void* LoadModuleEntry(const char* file, const char* entry, std::string* error);

/// Loads `file` as above and returns its handle (for dlsym); null with
/// `*error` naming the file and the reason.
void* LoadModule(const char* file, std::string* error);

}  // namespace feeler::common::internal
