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
  // Frames go over in batches: one lock per batch, not per frame. Each
  // batch's pages are written for the first time once (a page fault each):
  // batches of 64 frames, 40 KB, where 256 were 160 KB. Up to kQueued of them
  // wait for the consumer, so that a thread that loses its time slice to
  // the other (two cores, three threads with the log's reader) does not stop
  // the other at the next batch: one slot made the localiser and the
  // consumer take turns batch by batch.
  static constexpr size_t kBatch = 64;
  static constexpr size_t kQueued = 4;
  void HandOver();
  void Stop();  // Hands over the rest and joins the consumer.
  void Run();
  void RethrowConsumerError();

  Consumer consume_;
  bool threaded_ = false;
  std::vector<contact::FrameResult> filling_;  // The producer's.
  // Handed over, not yet taken: ready_[(first_ + i) % kQueued], i < queued_
  // (the others are empty, with their capacity kept).
  std::vector<contact::FrameResult> ready_[kQueued];
  size_t first_ = 0, queued_ = 0;
  std::vector<contact::FrameResult> working_;  // The consumer's.
  std::mutex mutex_;
  std::condition_variable changed_;
  bool done_ = false;
  std::exception_ptr consumer_error_;  // Under mutex_, until rethrown.
  bool consumer_failed_ = false;       // Under mutex_.
  std::thread thread_;
};

}  // namespace feeler::pipeline::internal
