// The surface module's entry point (surface_module.h).
#include "mapping/surface_module.h"

extern "C" const feeler::mapping::internal::SurfaceFunctions* feeler_surface_functions() {
  using namespace feeler::mapping::internal;
  static const SurfaceFunctions functions{&EstimateNormals, &MedianSpacing, &Triangulate,
                                          &WritePcd};
  return &functions;
}
