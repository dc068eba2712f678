// Internal: hands the localised frames to their consumers (the map, the
// evaluation, the output files) in a second thread, in frame order, while the
// localiser goes on with the next frames.
#pragma once

#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "feeler/contact/log_localiser.h"

namespace feeler::pipeline::internal {

class FramePipe {
 public:
  using Consumer = std::function<void(const contact::FrameResult&)>;
  /// `consume` gets every pushed frame once, in push order, in one thread
  /// (this one when the machine has a single core).
  explicit FramePipe(Consumer consume);
  /// Waits for the consumer like Finish(), without rethrowing its error.
  ~FramePipe();
  FramePipe(const FramePipe&) = delete;
  FramePipe& operator=(const FramePipe&) = delete;

  /// Rethrows, on this thread, an exception the consumer threw (the frames
  /// handed over after it are dropped).
  void Push(const contact::FrameResult& frame);
  /// Returns when every pushed frame has been consumed; rethrows an exception
  /// the consumer threw and Push has not yet rethrown.
  void Finish();

 private:
  // Frames go over in batches: one lock per batch, not per frame. Three
  // batches of 64 frames are 120 KB of pages written for the first time (a
  // page fault each), where 256 were 470 KB.
  static constexpr size_t kBatch = 64;
  void HandOver();
  void Stop();  // Hands over the rest and joins the consumer.
  void Run();
  void RethrowConsumerError();

  Consumer consume_;
  bool threaded_ = false;
  std::vector<contact::FrameResult> filling_;  // The producer's.
  std::vector<contact::FrameResult> ready_;    // Handed over, not yet taken.
  std::vector<contact::FrameResult> working_;  // The consumer's.
  std::mutex mutex_;
  std::condition_variable changed_;
  bool ready_full_ = false, done_ = false;
  std::exception_ptr consumer_error_;  // Under mutex_, until rethrown.
  bool consumer_failed_ = false;       // Under mutex_.
  std::thread thread_;
};

}  // namespace feeler::pipeline::internal
