// The frame pipe's consumer thread: every frame once, in order, and an
// exception of the consumer rethrown on the producer's thread, never
// std::terminate.
#include "../../src/pipeline/frame_pipe.h"

#include <gtest/gtest.h>

#include <stdexcept>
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

}  // namespace
}  // namespace feeler::pipeline::internal
