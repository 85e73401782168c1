// ExplorationConfig and EpsilonSchedule: PyMARL's linear epsilon decay in t_env (cadp-reference
// section 3.4): epsilon_start at t_env 0, epsilon_finish from epsilon_anneal_t_env on, linear in
// between. RunConfig.exploration; the value-based algorithms' behaviour policy reads it.
#ifndef CADP_CORE_ROLLOUT_EXPLORATION_H_
#define CADP_CORE_ROLLOUT_EXPLORATION_H_

#include <algorithm>
#include <cstdint>

namespace cadp {

struct ExplorationConfig {
  double epsilon_start = 1.0;
  double epsilon_finish = 0.05;
  int64_t epsilon_anneal_t_env = 50000;
};

class EpsilonSchedule {
 public:
  EpsilonSchedule(double start, double finish, int64_t anneal_t_env)
      : start_(start), finish_(finish), anneal_(anneal_t_env) {}
  explicit EpsilonSchedule(const ExplorationConfig& c)
      : EpsilonSchedule(c.epsilon_start, c.epsilon_finish, c.epsilon_anneal_t_env) {}

  double At(int64_t t_env) const {
    if (anneal_ <= 0 || t_env >= anneal_) return finish_;
    const double fraction = static_cast<double>(std::max<int64_t>(t_env, 0)) / anneal_;
    return start_ + (finish_ - start_) * fraction;
  }

 private:
  double start_, finish_;
  int64_t anneal_;
};

}  // namespace cadp

#endif  // CADP_CORE_ROLLOUT_EXPLORATION_H_
