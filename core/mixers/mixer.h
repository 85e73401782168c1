// Mixer: maps the per-agent Q-values of the chosen actions and the state to Q_tot (design
// section 2). The mixers (vdn.cc, qmix.cc, qplex.cc, ...) register themselves in
// core/mixers/registry.h; MakeMixer builds the one a MixerConfig names.
//
// Rows are transitions (any order, one per (episode, time step)): agent_qs [R, N] and states
// [R, S] -> q_tot [R, 1]. QPLEX also reads the joint action (one-hot, [R, N*A]) and the greedy
// per-agent values max_a Q_i [R, N] (constants, as the authors' learner detaches them). A mixer may
// return extra loss terms by name (QPLEX: its attention-logit regularizer), which the learner adds
// to the loss.
//
// Parameter names are PyTorch state_dict names of the equivalent PyMARL/QPLEX modules
// (hyper_w_1.weight, V.0.weight, attention_weight.selector_extractors.0.0.weight, ...).
//
// Not thread-safe: a learner owns its mixers.
//
// Example:
//   ASSIGN_OR_RETURN(auto mixer, MakeMixer<float>(config, spec, &rng));
//   auto out = mixer->Forward(tape, {.agent_qs = taken, .states = tape.InputRef(&states)});
//   // out.q_tot [R, 1]
#ifndef CADP_CORE_MIXERS_MIXER_H_
#define CADP_CORE_MIXERS_MIXER_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/envs/spec.h"
#include "core/mixers/mixer_config.h"
#include "core/mixers/registry.h"
#include "core/nn/layers.h"
#include "core/nn/tape.h"
#include "core/util/rng.h"

namespace cadp {

template <typename T>
struct MixerInput {
  nn::Var<T> agent_qs;                            // [R, N]
  nn::Var<T> states;                              // [R, S] (constant)
  const nn::Matrix<T>* actions_onehot = nullptr;  // [R, N*A] (needs_actions() mixers)
  const nn::Matrix<T>* max_agent_qs = nullptr;    // [R, N] (needs_actions() mixers)
};

// One extra term of the loss, [1, 1], by name (e.g. "attend_reg").
template <typename T>
struct MixerLoss {
  std::string name;
  nn::Var<T> value;
};

template <typename T>
struct MixerOutput {
  nn::Var<T> q_tot;                    // [R, 1]
  std::vector<MixerLoss<T>> losses;  // added to the loss, in this order
};

template <typename T>
class Mixer : public nn::Module<T> {
 public:
  virtual MixerOutput<T> Forward(nn::Tape<T>& tape, const MixerInput<T>& input) = 0;
  // Whether Forward reads actions_onehot and max_agent_qs (QPLEX).
  virtual bool needs_actions() const { return false; }
};

// PyTorch's nn.Sequential of Linear layers with ReLU between them: names "<prefix>.0",
// "<prefix>.2", ... (the ReLUs take the odd indices). The last Linear may drop its bias.
template <typename T>
class Sequential : public nn::Module<T> {
 public:
  // sizes = {in, hidden..., out}.
  Sequential(const std::vector<nn::Index>& sizes, bool last_bias, Rng* rng);
  nn::Var<T> Forward(nn::Tape<T>& tape, nn::Var<T> x);
  void AppendParameters(absl::string_view prefix, nn::ParameterList<T>* out) override;
  // Single-layer sequences are plain Linears in PyTorch (no ".0"): e.g. PyMARL's hyper_w_1.
  void set_flat(bool flat) { flat_ = flat; }

 private:
  std::vector<std::unique_ptr<nn::Linear<T>>> layers_;
  bool flat_ = false;
};

// The mixer config.name names, after ValidateMixerConfig; nullptr for "none" (IQL).
template <typename T>
absl::StatusOr<std::unique_ptr<Mixer<T>>> MakeMixer(const MixerConfig& config,
                                                    const EnvironmentSpec& spec, Rng* rng);

extern template class Sequential<float>;
extern template class Sequential<double>;

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_MIXER_H_
