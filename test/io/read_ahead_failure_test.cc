// An exception thrown while a log directory is read ahead in a second thread
// reaches the thread that reads the events, after the events read before it:
// a failing read gives an error to the caller, never std::terminate.
#include <gtest/gtest.h>

#include <atomic>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include "../common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::io::internal {
// src/io/log_source.cc: called by the read-ahead thread before each event.
std::function<void()>& ReadAheadFaultForTesting();
}  // namespace feeler::io::internal

namespace feeler::io {
namespace {

// Makes every read-ahead thread throw std::runtime_error("disk on fire") at
// its read number `after` + 1, counted over all threads; removed on exit.
class ReadFault {
 public:
  explicit ReadFault(int64_t after) {
    auto reads = std::make_shared<std::atomic<int64_t>>(0);
    internal::ReadAheadFaultForTesting() = [reads, after] {
      if (reads->fetch_add(1) >= after) throw std::runtime_error("disk on fire");
    };
  }
  ~ReadFault() { internal::ReadAheadFaultForTesting() = nullptr; }
};

TEST(LogSource, AnExceptionOfTheReadAheadReachesTheReaderAfterTheEventsBeforeIt) {
  if (std::thread::hardware_concurrency() < 2)
    GTEST_SKIP() << "no read-ahead on one core";
  const testing::ScenarioRun& run = testing::Simulated("pool_wall");
  ASSERT_TRUE(run.ok) << run.error;
  constexpr int64_t kReads = 10000;  // Of ~21 000 events, in the third batch.
  ReadFault fault(kReads);
  std::string error;
  std::unique_ptr<LogSource> source = OpenLog(run.dir, BagTopics(), &error);
  ASSERT_TRUE(source) << error;
  int64_t events = 0;
  LogEvent e;
  try {
    while (source->Next(&e)) ++events;
    ADD_FAILURE() << "the log read to its end (" << events << " events)";
  } catch (const std::runtime_error& x) {
    EXPECT_STREQ(x.what(), "disk on fire");
  }
  EXPECT_EQ(events, kReads);
  // Once failed, the source stays failed.
  EXPECT_THROW(source->Next(&e), std::runtime_error);
}

// --poses window reads the log in three threads (the replay's producer, the
// localisation, their read-aheads): wherever the read fails, Reconstruct
// throws in the caller's thread.
TEST(LogSource, AnExceptionOfTheReadAheadInTheWindowReplayReachesReconstructsCaller) {
  if (std::thread::hardware_concurrency() < 2)
    GTEST_SKIP() << "no read-ahead on one core";
  const testing::ScenarioRun& run = testing::Simulated("pool_wall");
  ASSERT_TRUE(run.ok) << run.error;
  for (const int64_t after : {int64_t{3000}, int64_t{30000}}) {
    testing::TempDir out("read_fault");
    pipeline::ReconstructOptions o;
    o.log_dir = run.dir;
    o.output_dir = out.str();
    o.write_report = false;
    o.poses = pipeline::PoseMode::kWindow;
    LogInfo info;
    std::string error;
    ASSERT_TRUE(ReadLogInfo(run.dir, &info, &error)) << error;
    ASSERT_TRUE(pipeline::ResolveConfig(info, "", {}, &o.config, &error)) << error;
    ReadFault fault(after);
    pipeline::ReconstructSummary summary;
    EXPECT_THROW(pipeline::Reconstruct(o, &summary), std::runtime_error) << after;
  }
}

}  // namespace
}  // namespace feeler::io
