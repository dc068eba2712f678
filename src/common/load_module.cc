#include "common/load_module.h"

#include <dlfcn.h>

#include <filesystem>

namespace feeler::common::internal {

void* LoadModule(const char* file, std::string* error) {
  // The build tree and the install tree both keep the modules beside the
  // library that holds this function.
  std::string path = file;
  Dl_info self;
  if (dladdr(reinterpret_cast<void*>(&LoadModuleEntry), &self) != 0 &&
      self.dli_fname != nullptr) {
    const std::filesystem::path beside =
        std::filesystem::path(self.dli_fname).parent_path() / file;
    std::error_code ec;
    if (std::filesystem::exists(beside, ec)) path = beside.string();
  }
  void* handle = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
  if (handle == nullptr) {
    const char* reason = dlerror();
    *error = "cannot load " + path + ": " + (reason ? reason : "unknown reason");
  }
  return handle;
}

void* LoadModuleEntry(const char* file, const char* entry, std::string* error) {
  void* handle = LoadModule(file, error);
  if (handle == nullptr) return nullptr;
  void* address = dlsym(handle, entry);
  if (address == nullptr) *error = std::string("cannot load ") + file + ": no " + entry;
  return address;
}

}  // namespace feeler::common::internal
