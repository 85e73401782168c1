#include "server/executor.h"

#include <atomic>
#include <thread>
#include <vector>

#include "absl/synchronization/notification.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

TEST(ExecutorTest, RunsEveryAcceptedTaskOnAWorker) {
  // What the tasks touch is declared before the executor, so it outlives the workers.
  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<int> ran{0}, on_caller{0};
  absl::Notification all;
  Executor executor(2, 8);
  for (int i = 0; i < 10; ++i) {
    ASSERT_TRUE(executor
                    .Submit([&](const absl::Status& admitted) {
                      EXPECT_TRUE(admitted.ok()) << admitted;
                      on_caller += std::this_thread::get_id() == caller ? 1 : 0;
                      if (++ran == 10) all.Notify();
                    })
                    .ok());
  }
  all.WaitForNotification();
  EXPECT_EQ(on_caller.load(), 0);
  EXPECT_EQ(executor.threads(), 2);
}

// Workers held on a notification, so the counts are exact.
TEST(ExecutorTest, RefusesBeyondWorkersAndQueueNamingTheFlags) {
  absl::Notification release;
  std::atomic<int> ran{0};
  Executor executor(2, 3);
  auto blocked = [&](const absl::Status& admitted) {
    if (admitted.ok()) release.WaitForNotification();
    ++ran;
  };
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(executor.Submit(blocked).ok()) << i;
  const absl::Status full = executor.Submit(blocked);
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(full.message().find("--rpc_queue=3"), absl::string_view::npos) << full;
  EXPECT_NE(full.message().find("--rpc_threads=2"), absl::string_view::npos) << full;
  release.Notify();
  executor.Shutdown();
  EXPECT_EQ(ran.load(), 5);  // the refused one was never called
}

TEST(ExecutorTest, QueueLimitZeroAcceptsOnlyWhatTheWorkersTake) {
  absl::Notification started, release;
  Executor executor(1, 0);
  ASSERT_TRUE(executor
                  .Submit([&](const absl::Status&) {
                    started.Notify();
                    release.WaitForNotification();
                  })
                  .ok());
  started.WaitForNotification();
  EXPECT_EQ(executor.Submit([](const absl::Status&) {}).code(),
            absl::StatusCode::kResourceExhausted);
  release.Notify();
}

TEST(ExecutorTest, ShutdownAnswersWaitingTasksAndFinishesRunningOnes) {
  absl::Notification started, release;
  std::atomic<bool> running_finished{false};
  std::vector<absl::StatusCode> answers;
  absl::Mutex mu;
  Executor executor(1, 4);
  ASSERT_TRUE(executor
                  .Submit([&](const absl::Status& admitted) {
                    ASSERT_TRUE(admitted.ok());
                    started.Notify();
                    release.WaitForNotification();
                    running_finished = true;
                  })
                  .ok());
  started.WaitForNotification();
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(executor
                    .Submit([&](const absl::Status& admitted) {
                      absl::MutexLock lock(&mu);
                      answers.push_back(admitted.code());
                    })
                    .ok());
  }
  EXPECT_EQ(executor.waiting(), 3);
  std::thread shutdown([&] { executor.Shutdown(); });
  // The waiting tasks are answered before the running one is waited for.
  auto three = [&]() ABSL_SHARED_LOCKS_REQUIRED(mu) { return answers.size() == 3; };
  {
    absl::MutexLock lock(&mu);
    mu.Await(absl::Condition(&three));
    for (absl::StatusCode code : answers) EXPECT_EQ(code, absl::StatusCode::kUnavailable);
  }
  EXPECT_FALSE(running_finished.load());
  release.Notify();
  shutdown.join();
  EXPECT_TRUE(running_finished.load());
  EXPECT_EQ(executor.Submit([](const absl::Status&) {}).code(), absl::StatusCode::kUnavailable);
  executor.Shutdown();  // idempotent
}

TEST(ExecutorTest, ConcurrentSubmittersNeverExceedTheBound) {
  absl::Notification release;
  std::atomic<int> accepted{0}, refused{0};
  Executor executor(3, 5);
  std::vector<std::thread> submitters;
  for (int t = 0; t < 8; ++t) {
    submitters.emplace_back([&] {
      for (int i = 0; i < 20; ++i) {
        const absl::Status st = executor.Submit([&](const absl::Status& admitted) {
          if (admitted.ok()) release.WaitForNotification();
        });
        (st.ok() ? accepted : refused)++;
      }
    });
  }
  for (std::thread& t : submitters) t.join();
  EXPECT_EQ(accepted.load(), 3 + 5);
  EXPECT_EQ(refused.load(), 8 * 20 - 8);
  release.Notify();
}

}  // namespace
}  // namespace cadp
