#include "pipeline/frame_pipe.h"

#include <utility>

namespace feeler::pipeline::internal {

FramePipe::FramePipe(Consumer consume)
    : consume_(std::move(consume)), threaded_(std::thread::hardware_concurrency() > 1) {
  if (!threaded_) return;
  for (auto* v : {&filling_, &ready_, &working_}) v->reserve(kBatch);
  thread_ = std::thread([this] { Run(); });
}

FramePipe::~FramePipe() { Stop(); }

void FramePipe::Push(const contact::FrameResult& frame) {
  if (!threaded_) {
    consume_(frame);
    return;
  }
  filling_.push_back(frame);
  if (filling_.size() >= kBatch) {
    HandOver();
    RethrowConsumerError();
  }
}

void FramePipe::HandOver() {
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [this] { return !ready_full_; });
  std::swap(filling_, ready_);
  ready_full_ = true;
  changed_.notify_all();
  lock.unlock();
  filling_.clear();
}

void FramePipe::Finish() {
  Stop();
  RethrowConsumerError();
}

void FramePipe::RethrowConsumerError() {
  std::exception_ptr error;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    std::swap(error, consumer_error_);
  }
  if (error) std::rethrow_exception(error);
}

void FramePipe::Stop() {
  if (!thread_.joinable()) return;
  if (!filling_.empty()) HandOver();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    done_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

void FramePipe::Run() {
  for (;;) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [this] { return ready_full_ || done_; });
      if (!ready_full_) return;  // Done, and everything taken.
      std::swap(ready_, working_);
      ready_full_ = false;
    }
    changed_.notify_all();
    // After an exception the rest is drained unconsumed, so that the
    // producer never waits on a stopped consumer; Push or Finish rethrows it.
    bool failed;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      failed = consumer_failed_;
    }
    if (!failed) {
      try {
        for (const contact::FrameResult& f : working_) consume_(f);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex_);
        consumer_error_ = std::current_exception();
        consumer_failed_ = true;
      }
    }
    working_.clear();
  }
}

}  // namespace feeler::pipeline::internal
