#include "core/util/parallel.h"

#include <pthread.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>
#include <vector>

namespace cadp {
namespace {

// Tokens of the learner thread cap.
class Budget {
 public:
  void SetCap(int cap) {
    std::lock_guard<std::mutex> lock(mu_);
    // A lower cap takes effect as the tokens held now come back.
    cap_ = cap;
    cv_.notify_all();
  }
  int cap() {
    std::lock_guard<std::mutex> lock(mu_);
    return cap_;
  }
  void AcquireOne() {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait(lock, [&] { return in_use_ < cap_; });
    ++in_use_;
  }
  int TryAcquire(int want) {
    std::lock_guard<std::mutex> lock(mu_);
    const int got = std::max(0, std::min(want, cap_ - in_use_));
    in_use_ += got;
    return got;
  }
  void Release(int count) {
    std::lock_guard<std::mutex> lock(mu_);
    in_use_ -= count;
    cv_.notify_all();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int cap_ = HardwareThreads();
  int in_use_ = 0;
};

Budget& TheBudget() {
  static Budget* budget = new Budget();
  return *budget;
}

// Helper threads, started on demand and kept (never joined: the pool lives as long as the
// process, like the libraries' own pools).
class Pool {
 public:
  void Submit(std::function<void()> task) {
    std::lock_guard<std::mutex> lock(mu_);
    tasks_.push_back(std::move(task));
    if (idle_ == 0) {
      std::thread([this] { Loop(); }).detach();
    } else {
      cv_.notify_one();
    }
  }

 private:
  void Loop() {
    SetCurrentThreadName("cadp-learner");
    std::unique_lock<std::mutex> lock(mu_);
    for (;;) {
      while (tasks_.empty()) {
        ++idle_;
        cv_.wait(lock);
        --idle_;
      }
      std::function<void()> task = std::move(tasks_.front());
      tasks_.pop_front();
      lock.unlock();
      task();
      lock.lock();
    }
  }

  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> tasks_;
  int idle_ = 0;
};

Pool& ThePool() {
  static Pool* pool = new Pool();
  return *pool;
}

}  // namespace

void SetCurrentThreadName(const char* name) { pthread_setname_np(pthread_self(), name); }

int HardwareThreads() { return std::max(1u, std::thread::hardware_concurrency()); }

void SetLearnerThreadCap(int cap) { TheBudget().SetCap(std::max(1, cap)); }
int LearnerThreadCap() { return TheBudget().cap(); }

void ParallelShards(int n, const std::function<void(int)>& fn) {
  if (n <= 0) return;
  Budget& budget = TheBudget();
  budget.AcquireOne();
  const int helpers = n > 1 ? budget.TryAcquire(n - 1) : 0;
  if (helpers == 0) {
    for (int i = 0; i < n; ++i) fn(i);
    budget.Release(1);
    return;
  }
  // Every thread takes the next shard index until none are left.
  struct State {
    std::atomic<int> next{0};
    std::mutex mu;
    std::condition_variable cv;
    int done = 0;  // helpers finished
  };
  auto state = std::make_shared<State>();
  auto drain = [state, n, &fn] {
    for (int i = state->next.fetch_add(1); i < n; i = state->next.fetch_add(1)) fn(i);
  };
  for (int h = 0; h < helpers; ++h) {
    ThePool().Submit([state, drain] {
      drain();
      std::lock_guard<std::mutex> lock(state->mu);
      ++state->done;
      state->cv.notify_all();
    });
  }
  drain();
  {
    std::unique_lock<std::mutex> lock(state->mu);
    state->cv.wait(lock, [&] { return state->done == helpers; });
  }
  budget.Release(1 + helpers);
}

}  // namespace cadp
