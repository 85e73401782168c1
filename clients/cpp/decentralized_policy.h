// cadp::DecentralizedPolicy: an exported decentralized policy (a policy file or an ExportPolicy
// reply), run without the server.
//
// The forward is CADP(D) (confidence fixed to the identity: each agent uses only its own
// observation history; docs/export.md) or the RNN agent's, computed by core's Policy with the
// same equations the server's Act uses, so Q-values match the server's decentralized Act on the
// same observations. The policy keeps the recurrent state and last actions of its environments
// between Act calls; Reset starts new episodes. Greedy actions break ties by the lowest index,
// as the server does.
//
// Thread-safety: Step is const and safe from any number of threads; Act and Reset change the
// recurrent state and need external synchronization.
//
// Example:
//   ASSIGN_OR_RETURN(cadp::DecentralizedPolicy policy, cadp::DecentralizedPolicy::Load("p.npz"));
//   policy.Reset(/*envs=*/1);
//   std::vector<float> q;
//   ASSIGN_OR_RETURN(std::vector<int32_t> actions, policy.Act(obs, avail, &q));
#ifndef CADP_CLIENTS_CPP_DECENTRALIZED_POLICY_H_
#define CADP_CLIENTS_CPP_DECENTRALIZED_POLICY_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "clients/cpp/client.h"
#include "core/agents/policy.h"

namespace cadp {

class DecentralizedPolicy {
 public:
  // From a policy file (policy_file.h). NOT_FOUND, INVALID_ARGUMENT as ReadPolicyFile, or
  // INVALID_ARGUMENT naming a missing or mis-shaped tensor.
  static absl::StatusOr<DecentralizedPolicy> Load(const std::string& path);
  // From an ExportPolicy reply (or a file read with ReadPolicyFile).
  static absl::StatusOr<DecentralizedPolicy> FromExport(const ExportedPolicy& exported);

  int n_agents() const { return policy_->n_agents(); }
  int n_actions() const { return policy_->n_actions(); }
  int obs_size() const { return policy_->obs_size(); }
  int hidden_size() const { return policy_->hidden_size(); }
  const v1::PolicyInputLayout& layout() const { return layout_; }
  int64_t t_env() const { return t_env_; }

  // One stateless step for E environments, E = obs.size() / (N * O): obs [E, N, O],
  // last_actions [E, N] (-1 = none, at episode start), hidden_in [E, N, H] (zeros at episode
  // start) -> hidden_out [E, N, H] (may alias hidden_in), q_out [E, N, A].
  absl::Status Step(absl::Span<const float> obs, absl::Span<const int32_t> last_actions,
                    absl::Span<const float> hidden_in, absl::Span<float> hidden_out,
                    absl::Span<float> q_out) const;

  // New episodes for `envs` environments (zero recurrent state, no last actions).
  void Reset(int envs = 1);
  // Greedy actions [E * N] for observations [E, N, O] of the current episodes, advancing the
  // recurrent state. `avail_actions` [E, N, A] 0/1, or empty for all available; `q_values`, if
  // not null, receives Q [E, N, A]. A different E than the state holds resets to E episodes.
  absl::StatusOr<std::vector<int32_t>> Act(absl::Span<const float> obs,
                                           absl::Span<const uint8_t> avail_actions = {},
                                           std::vector<float>* q_values = nullptr);

 private:
  DecentralizedPolicy(std::shared_ptr<const Policy> policy, v1::PolicyInputLayout layout,
                      int64_t t_env)
      : policy_(std::move(policy)), layout_(std::move(layout)), t_env_(t_env) {}

  std::shared_ptr<const Policy> policy_;
  v1::PolicyInputLayout layout_;
  int64_t t_env_ = 0;
  int envs_ = 0;
  std::vector<float> hidden_;
  std::vector<int32_t> last_actions_;
};

}  // namespace cadp

#endif  // CADP_CLIENTS_CPP_DECENTRALIZED_POLICY_H_
