// ParallelShards: runs n independent pieces of work ("shards") on the calling thread and on
// helper threads of one process-wide pool, as many at once as the process-wide learner thread
// cap allows. Which thread runs which shard is left to chance, so a caller gets reproducible
// results only when each shard's work depends on nothing but its index (the learner's shards
// each own their tape, gradients and sub-batch; core/learners/q_learner.h).
//
// The cap (SetLearnerThreadCap; default: the machine's hardware threads) bounds how many threads
// compute shards at once across the whole process: each ParallelShards call first takes one
// token for its own thread (waiting while all are taken), then as many more as are free at that
// moment, up to n - 1; shards beyond the threads it got run one after another. A call never waits
// for helper threads it did not get, so runs that share a small cap slow down but do not stall.
//
// Thread-safety: ParallelShards is safe for concurrent use; SetLearnerThreadCap may be called at
// any time (it applies to calls that start afterwards).
//
// Example:
//   std::vector<double> partial(4);
//   cadp::ParallelShards(4, [&](int shard) { partial[shard] = Work(shard); });
#ifndef CADP_CORE_UTIL_PARALLEL_H_
#define CADP_CORE_UTIL_PARALLEL_H_

#include <functional>

namespace cadp {

// The machine's hardware threads (at least 1).
int HardwareThreads();

// At most `cap` threads compute shards at once in this process (cap >= 1; clamped).
void SetLearnerThreadCap(int cap);
int LearnerThreadCap();

// Runs fn(0) ... fn(n - 1), each exactly once, and returns when all have returned.
void ParallelShards(int n, const std::function<void(int)>& fn);

// Names the calling thread (at most 15 characters; /proc/<pid>/task/<tid>/comm, top -H, gdb), so
// that a count of a process's threads by name says which part of it made them. A thread that is
// not named carries its creator's name.
void SetCurrentThreadName(const char* name);

}  // namespace cadp

#endif  // CADP_CORE_UTIL_PARALLEL_H_
