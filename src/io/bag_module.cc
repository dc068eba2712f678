#include "io/bag_module.h"

#ifdef FEELER_BAG_MODULE_FILE
#include <mutex>

#include "common/load_module.h"
#endif

namespace feeler::io::internal {

#ifdef FEELER_BAG_MODULE_FILE

const BagFunctions* LoadBagFunctions(std::string* error) {
  static std::once_flag once;
  static const BagFunctions* functions = nullptr;
  static std::string load_error;
  std::call_once(once, [] {
    using Entry = const BagFunctions* (*)();
    const auto entry = reinterpret_cast<Entry>(common::internal::LoadModuleEntry(
        FEELER_BAG_MODULE_FILE, "feeler_bag_functions", &load_error));
    if (entry != nullptr) functions = entry();
  });
  if (functions == nullptr) *error = "the bag reader: " + load_error;
  return functions;
}

#else

const BagFunctions* LoadBagFunctions(std::string*) { return feeler_bag_functions(); }

#endif

}  // namespace feeler::io::internal
