#include "mapping/surface_module.h"

#ifdef FEELER_SURFACE_MODULE_FILE
#include <future>

#include "common/load_module.h"
#endif

namespace feeler::mapping::internal {

#ifdef FEELER_SURFACE_MODULE_FILE

namespace {

struct Loaded {
  const SurfaceFunctions* functions = nullptr;
  std::string error;
};

Loaded Load() {
  Loaded l;
  using Entry = const SurfaceFunctions* (*)();
  const auto entry = reinterpret_cast<Entry>(common::internal::LoadModuleEntry(
      FEELER_SURFACE_MODULE_FILE, "feeler_surface_functions", &l.error));
  if (entry != nullptr) l.functions = entry();
  return l;
}

const std::shared_future<Loaded>& Loading() {
  static const std::shared_future<Loaded> loading =
      std::async(std::launch::async, &Load).share();
  return loading;
}

}  // namespace

void PreloadSurfaceFunctions() { Loading(); }

const SurfaceFunctions* LoadSurfaceFunctions(std::string* error) {
  const Loaded& l = Loading().get();
  if (l.functions == nullptr) *error = "the surface module: " + l.error;
  return l.functions;
}

#else

void PreloadSurfaceFunctions() {}

const SurfaceFunctions* LoadSurfaceFunctions(std::string*) {
  return feeler_surface_functions();
}

#endif

}  // namespace feeler::mapping::internal
