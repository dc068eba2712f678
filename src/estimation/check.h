// Always-on check for programmer errors inside the estimation module.
#pragma once

#include <cstdio>
#include <cstdlib>

#define FEELER_ESTIMATION_CHECK(cond, msg)                                             \
  do {                                                                                 \
    if (!(cond)) {                                                                     \
      std::fprintf(stderr, "%s:%d: check failed: %s: %s\n", __FILE__, __LINE__, #cond, \
                   msg);                                                               \
      std::abort();                                                                    \
    }                                                                                  \
  } while (0)
