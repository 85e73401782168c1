#include "server/executor.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/util/parallel.h"

namespace cadp {

Executor::Executor(int threads, int queue_limit) : queue_limit_(std::max(queue_limit, 0)) {
  threads = std::max(threads, 1);
  workers_.reserve(threads);
  for (int i = 0; i < threads; ++i) workers_.emplace_back([this] { Work(); });
}

Executor::~Executor() { Shutdown(); }

absl::Status Executor::Submit(Task task) {
  absl::MutexLock lock(&mu_);
  if (stopping_) return absl::UnavailableError("server is shutting down");
  // Counted together: a task that a worker has not yet woken up to take is still a free worker's.
  const int in_flight = running_ + static_cast<int>(queue_.size());
  if (in_flight >= static_cast<int>(workers_.size()) + queue_limit_) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "the server is busy: ", running_, " blocking calls are running and ", queue_.size(),
        " waiting, its limit (--rpc_threads=", workers_.size(), ", --rpc_queue=", queue_limit_,
        "); retry with backoff, or raise --rpc_queue (or --rpc_threads) on cadp-server"));
  }
  queue_.push_back(std::move(task));
  return absl::OkStatus();
}

void Executor::Work() {
  SetCurrentThreadName("cadp-rpc");
  for (;;) {
    Task task;
    {
      absl::MutexLock lock(&mu_);
      auto ready = [this]()
                       ABSL_SHARED_LOCKS_REQUIRED(mu_) { return stopping_ || !queue_.empty(); };
      mu_.Await(absl::Condition(&ready));
      // Shutdown() takes what still waits; a worker only finishes the task it holds.
      if (stopping_) return;
      task = std::move(queue_.front());
      queue_.pop_front();
      ++running_;
    }
    task(absl::OkStatus());
    absl::MutexLock lock(&mu_);
    --running_;
  }
}

void Executor::Shutdown() {
  absl::MutexLock shutdown_lock(&shutdown_mu_);
  if (joined_) return;
  std::deque<Task> waiting;
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
    waiting.swap(queue_);
  }
  // Outside mu_: a task's answer may take gRPC's locks, and a task may be called only once.
  const absl::Status refused = absl::UnavailableError("server is shutting down");
  for (Task& task : waiting) task(refused);
  for (std::thread& worker : workers_) worker.join();
  joined_ = true;
}

int Executor::running() const {
  absl::MutexLock lock(&mu_);
  return running_;
}

int Executor::waiting() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(queue_.size());
}

}  // namespace cadp
