// The frame pipe's consumer thread: every frame once, in order, and an
// exception of the consumer rethrown on the producer's thread, never
// std::terminate.
#include "../../src/pipeline/frame_pipe.h"

#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

namespace feeler::pipeline::internal {
namespace {

contact::FrameResult Frame(int64_t stamp_ns) {
  contact::FrameResult f;
  f.stamp_ns = stamp_ns;
  return f;
}

TEST(FramePipe, HandsEveryFrameOverOnceInOrder) {
  std::vector<int64_t> seen;
  {
    FramePipe pipe(
        [&seen](const contact::FrameResult& f) { seen.push_back(f.stamp_ns); });
    for (int64_t i = 0; i < 1000; ++i) pipe.Push(Frame(i));
    pipe.Finish();
  }
  ASSERT_EQ(seen.size(), 1000u);
  for (int64_t i = 0; i < 1000; ++i) EXPECT_EQ(seen[i], i);
}

TEST(FramePipe, AnExceptionOfTheConsumerReachesTheProducer) {
  // The consumer throws at frame 300; with the 64-frame batches (or on the
  // calling thread on a single core) Push or Finish rethrows it, and the
  // frames after it are not consumed.
  int consumed = 0;
  bool thrown = false;
  try {
    FramePipe pipe([&consumed](const contact::FrameResult& f) {
      if (f.stamp_ns == 300) throw std::runtime_error("consumer failed at 300");
      ++consumed;
    });
    for (int64_t i = 0; i < 2000; ++i) pipe.Push(Frame(i));
    pipe.Finish();
  } catch (const std::runtime_error& e) {
    thrown = true;
    EXPECT_STREQ(e.what(), "consumer failed at 300");
  }
  EXPECT_TRUE(thrown);
  EXPECT_EQ(consumed, 300);
}

TEST(FramePipe, TheProducerRunsAheadOfAStalledConsumerByQueuedBatches) {
  if (std::thread::hardware_concurrency() <= 1)
    GTEST_SKIP() << "the consumer runs on the calling thread on one core";
  // The consumer stalls on the first frame until the producer has pushed
  // 5 batches of 64 behind it (4 queued, the 5th being filled: 64 + 4 × 64 +
  // 63 frames fit without a wait). With one slot, as before, the producer
  // would wait at frame 192 for the stalled consumer: then the consumer's
  // wait times out (10 s, far beyond any scheduling delay) and the test
  // fails instead of hanging.
  constexpr int64_t kAhead = 64 + 4 * 64 + 63;
  std::mutex mutex;
  std::condition_variable cv;
  bool released = false, timed_out = false;
  std::vector<int64_t> seen;
  {
    FramePipe pipe([&](const contact::FrameResult& f) {
      if (f.stamp_ns == 0) {
        std::unique_lock<std::mutex> lock(mutex);
        timed_out =
            !cv.wait_for(lock, std::chrono::seconds(10), [&] { return released; });
      }
      seen.push_back(f.stamp_ns);
    });
    for (int64_t i = 0; i < kAhead; ++i) pipe.Push(Frame(i));
    {
      const std::lock_guard<std::mutex> lock(mutex);
      released = true;
    }
    cv.notify_all();
    for (int64_t i = kAhead; i < 1000; ++i) pipe.Push(Frame(i));
    pipe.Finish();
  }
  EXPECT_FALSE(timed_out);
  ASSERT_EQ(seen.size(), 1000u);
  for (int64_t i = 0; i < 1000; ++i) EXPECT_EQ(seen[i], i);
}

}  // namespace
}  // namespace feeler::pipeline::internal
