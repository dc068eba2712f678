// The Ceres side of the library (libfeeler_solver.so in a shared x86-64
// build, src/estimation/solver_module.cc): `feeler` starts without Ceres,
// and the first call into the solver loads it behind the same API.
#include <gtest/gtest.h>
#include <link.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>

#include "common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/estimation/batch_smoother.h"

namespace feeler::estimation {
namespace {

bool Loaded(const char* name) {
  struct Query {
    const char* name;
    bool found;
  } q{name, false};
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void* data) {
        auto* q = static_cast<Query*>(data);
        if (info->dlpi_name != nullptr && std::strstr(info->dlpi_name, q->name))
          q->found = true;
        return 0;
      },
      &q);
  return q.found;
}

// What the loader reports loading (LD_DEBUG=files) for `args`.
std::string LoadedBy(const std::string& args) {
  const std::string cli = std::string(FEELER_BINARY_DIR) + "/feeler";
  std::string out;
  FILE* p = popen(("LD_DEBUG=files " + cli + " " + args + " 2>&1").c_str(), "r");
  if (p == nullptr) return out;
  char buf[4096];
  for (size_t n; (n = fread(buf, 1, sizeof buf, p)) > 0;) out.append(buf, n);
  pclose(p);
  return out;
}

TEST(SolverModule, TheCliStartsWithoutCeres) {
  if (!std::filesystem::exists(std::string(FEELER_BINARY_DIR) + "/libfeeler_solver.so"))
    GTEST_SKIP() << "no solver module (static build or not x86-64): Ceres is linked in";
  if (!std::filesystem::exists(std::string(FEELER_BINARY_DIR) + "/feeler"))
    GTEST_SKIP() << "the feeler executable is not built";
  const std::string out = LoadedBy("--version");
  ASSERT_NE(out.find("libfeeler.so"), std::string::npos) << out;  // LD_DEBUG worked.
  // Ceres is linked into the module (Debian's CMake config takes libceres.a):
  // its shared dependencies stand for it.
  EXPECT_EQ(out.find("libfeeler_solver"), std::string::npos) << out;
  EXPECT_EQ(out.find("libglog"), std::string::npos) << out;
  EXPECT_EQ(out.find("libcholmod"), std::string::npos) << out;
}

// The default reconstruct (poses from the motion capture) needs no solver:
// a call into the module on that path (CalibrationResult::Find once did)
// costs ≈ 10 ms of loading on a 70 s log's ≈ 60 ms.
TEST(SolverModule, TheDefaultReconstructRunsWithoutCeres) {
  if (!std::filesystem::exists(std::string(FEELER_BINARY_DIR) + "/libfeeler_solver.so"))
    GTEST_SKIP() << "no solver module (static build or not x86-64): Ceres is linked in";
  if (!std::filesystem::exists(std::string(FEELER_BINARY_DIR) + "/feeler"))
    GTEST_SKIP() << "the feeler executable is not built";
  const testing::ScenarioRun& run = testing::Simulated("pool_wall", {"duration_s=6"});
  ASSERT_TRUE(run.ok) << run.error;
  testing::TempDir out("solver_module_reconstruct");
  const std::string loaded =
      LoadedBy("reconstruct " + run.dir + " -o " + out.str() + " --no-report");
  ASSERT_NE(loaded.find("libfeeler.so"), std::string::npos) << loaded;
  ASSERT_TRUE(std::filesystem::exists(out.str() + "/summary.json")) << loaded;
  EXPECT_EQ(loaded.find("libfeeler_solver"), std::string::npos);
  EXPECT_EQ(loaded.find("libcholmod"), std::string::npos);
}

TEST(SolverModule, TheFirstCallLoadsTheModule) {
  // A smoother without samples: constructed, solved (false, with Ceres'
  // side's message) and destroyed through the stubs.
  {
    BatchSmoother smoother{BatchSmoother::Options()};
    BatchSmoother::Summary summary;
    EXPECT_FALSE(smoother.Solve(SmootherInput(), &summary));
    EXPECT_FALSE(summary.message.empty());
    EXPECT_TRUE(smoother.keyframes().empty());
  }
  if (std::filesystem::exists(std::string(FEELER_BINARY_DIR) + "/libfeeler_solver.so")) {
    EXPECT_TRUE(Loaded("libfeeler_solver.so"));
    EXPECT_TRUE(Loaded("libglog"));
  }
}

}  // namespace
}  // namespace feeler::estimation
