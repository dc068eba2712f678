// Internal: the PCL side of the wall map (pcl_cloud.h) lives in a module of
// its own (libfeeler_surface.so), loaded on first use or in the background
// (WallMap::PreloadSurfaceModule): PCL's libraries cost a process ≈ 10 ms
// of loading and relocation, which the verbs that never build a surface
// need not pay, and the reconstruct job pays while it reads the log. A
// static build links pcl_cloud.cc in and loads nothing.
#pragma once

#include <string>

#include "mapping/pcl_cloud.h"

namespace feeler::mapping::internal {

struct SurfaceFunctions {
  decltype(&EstimateNormals) estimate_normals;
  decltype(&MedianSpacing) median_spacing;
  decltype(&Triangulate) triangulate;
  decltype(&WritePcd) write_pcd;
};

/// Starts loading the module in a second thread (once per process).
void PreloadSurfaceFunctions();
/// The module's functions (waits for the load); null with `*error` when the
/// module cannot be loaded.
const SurfaceFunctions* LoadSurfaceFunctions(std::string* error);

}  // namespace feeler::mapping::internal

/// The module's one entry point.
extern "C" const feeler::mapping::internal::SurfaceFunctions* feeler_surface_functions();
