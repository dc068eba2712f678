// The bag module's entry point (bag_module.h).
#include "io/bag_module.h"
#include "io/bag_source.h"

extern "C" const feeler::io::internal::BagFunctions* feeler_bag_functions() {
  static const feeler::io::internal::BagFunctions functions{
      &feeler::io::internal::OpenBagSource, &feeler::io::internal::WriteBagEvents};
  return &functions;
}
