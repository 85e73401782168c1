// Executor: a fixed pool of worker threads and a bounded queue for the unary calls that block (on
// a run's worker, for test episodes, for checkpoint I/O), so that none holds one of gRPC's
// callback threads and the server's thread count stays fixed however many such calls arrive.
// One thread per call (what handler.h did before) let a burst of clients start hundreds of
// threads, each with its own stack and its own share of two cores.
//
// A task submitted while `threads` tasks run and `queue_limit` wait is refused at once
// (RESOURCE_EXHAUSTED, naming the server flags that set the two numbers), so a client learns to
// back off instead of waiting behind a queue it cannot see. Shutdown() refuses new tasks, answers
// the waiting ones with UNAVAILABLE without running them, and joins the workers once the running
// tasks have returned.
//
// Thread-safety: safe for concurrent use. A task must not call Shutdown() (it would wait for
// itself) and should not wait for another task of the same executor (with every worker waiting,
// nothing runs the awaited one).
//
// Example:
//   Executor executor(/*threads=*/8, /*queue_limit=*/64);
//   absl::Status queued = executor.Submit([](const absl::Status& admitted) {
//     if (admitted.ok()) Work();  // else: shutting down, `admitted` says so; answer with it
//   });
//   if (!queued.ok()) Answer(queued);  // full, or shutting down: the task will not be called
#ifndef CADP_SERVER_EXECUTOR_H_
#define CADP_SERVER_EXECUTOR_H_

#include <deque>
#include <functional>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"

namespace cadp {

class Executor {
 public:
  // Called exactly once per accepted task: with OkStatus on a worker thread when its turn comes,
  // or with UNAVAILABLE on the thread calling Shutdown() if it was still waiting then.
  using Task = std::function<void(const absl::Status& admitted)>;

  // Starts `threads` workers (at least 1) at once; at most `queue_limit` tasks (at least 0) wait
  // for a free worker. Values below the minimum are raised to it.
  Executor(int threads, int queue_limit);
  ~Executor();  // Shutdown()
  Executor(const Executor&) = delete;
  Executor& operator=(const Executor&) = delete;

  // Queues `task`. OK: it will be called (see Task). RESOURCE_EXHAUSTED when every worker is busy
  // and the queue is full; UNAVAILABLE after Shutdown(). On an error `task` is never called, so
  // the caller answers for it.
  absl::Status Submit(Task task);

  // Refuses new tasks, calls every waiting task with UNAVAILABLE, waits for the running ones to
  // return and joins the workers. Idempotent; later calls return at once.
  void Shutdown();

  int threads() const { return static_cast<int>(workers_.size()); }
  int queue_limit() const { return queue_limit_; }
  // Tasks running and waiting now (for tests and logs; stale as soon as it returns).
  int running() const;
  int waiting() const;

 private:
  void Work();

  const int queue_limit_;
  mutable absl::Mutex mu_;
  std::deque<Task> queue_ ABSL_GUARDED_BY(mu_);
  int running_ ABSL_GUARDED_BY(mu_) = 0;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  // Serializes Shutdown(): a second caller waits until the workers are joined.
  absl::Mutex shutdown_mu_;
  std::vector<std::thread> workers_;  // fixed after the constructor; joined by Shutdown()
  bool joined_ ABSL_GUARDED_BY(shutdown_mu_) = false;
};

}  // namespace cadp

#endif  // CADP_SERVER_EXECUTOR_H_
