// Internal: the rows of a truth file read in a thread of their own, ahead of
// the frames that ask for them (contact_evaluation.cc, the truth of
// antenna.csv; reconstruction_evaluation.cc, pose.csv). The reading starts
// when the evaluator is made, before the log's first frame: the truth's
// parsing (two CSV files the size of the log's) runs beside the program's
// start and the frames' localisation instead of on the thread that takes the
// frames. At most kMaxChunks chunks of rows wait: memory does not grow with
// the log (~1.5 MB of antenna rows at most).
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

namespace feeler::evaluation::internal {

template <typename Row>
class RowPrefetch {
 public:
  /// Reads with `next` (true with the next row, false at the end) in a new
  /// thread. `next` is called in that thread only, until it returns false,
  /// throws, or the object is destroyed.
  explicit RowPrefetch(std::function<bool(Row*)> next)
      : next_(std::move(next)), thread_([this] { Produce(); }) {}

  ~RowPrefetch() {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    room_.notify_all();
    if (thread_.joinable()) thread_.join();
  }
  RowPrefetch(const RowPrefetch&) = delete;
  RowPrefetch& operator=(const RowPrefetch&) = delete;

  /// The next row, in the order `next` gave them; false at the end. What
  /// `next` threw is rethrown here, after the rows read before it.
  bool Next(Row* row) {
    if (index_ == chunk_.size()) {
      chunk_.clear();
      index_ = 0;
      std::unique_lock<std::mutex> lock(mutex_);
      ready_.wait(lock, [this] { return !chunks_.empty() || done_; });
      if (chunks_.empty()) {
        if (failure_) std::rethrow_exception(std::exchange(failure_, nullptr));
        return false;
      }
      chunk_ = std::move(chunks_.front());
      chunks_.pop_front();
      lock.unlock();
      room_.notify_one();
    }
    *row = std::move(chunk_[index_++]);
    return true;
  }

 private:
  // The first chunk is small: the first row is asked for at once.
  static constexpr std::size_t kFirstChunk = 32, kChunk = 512, kMaxChunks = 32;

  void Produce() {
    std::size_t size = kFirstChunk;
    for (bool more = true; more;) {
      std::vector<Row> chunk;
      std::exception_ptr failure;
      try {
        chunk.reserve(size);
        Row row;
        while (chunk.size() < size && (more = next_(&row)))
          chunk.push_back(std::move(row));
      } catch (...) {
        failure = std::current_exception();
        more = false;
      }
      size = kChunk;
      std::unique_lock<std::mutex> lock(mutex_);
      room_.wait(lock, [this] { return stop_ || chunks_.size() < kMaxChunks; });
      if (stop_) return;
      if (!chunk.empty()) chunks_.push_back(std::move(chunk));
      if (!more) {
        done_ = true;
        failure_ = failure;
      }
      lock.unlock();
      ready_.notify_one();
    }
  }

  std::function<bool(Row*)> next_;
  // The consumer's side: the chunk being read.
  std::vector<Row> chunk_;
  std::size_t index_ = 0;
  // Shared, under mutex_.
  std::mutex mutex_;
  std::condition_variable ready_, room_;
  std::deque<std::vector<Row>> chunks_;
  bool done_ = false, stop_ = false;
  std::exception_ptr failure_;
  std::thread thread_;  // Last: started once the rest exists.
};

}  // namespace feeler::evaluation::internal
