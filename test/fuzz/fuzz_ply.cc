// libFuzzer: the PLY reader (ASCII and binary meshes).
#include <cstddef>
#include <cstdint>
#include <string>

#include "feeler/geometry/ply_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  feeler::geometry::TriangleMesh mesh;
  std::string error;
  feeler::geometry::ParsePly(bytes, "fuzz.ply", &mesh, &error);
  return 0;
}
