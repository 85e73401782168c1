// LearnerBatch: an EpisodeBatch as the tensors PyMARL's value-based learners train on, and the
// parts of a learner step that are the same for all of them (QLearner, MaxQLearner,
// QtranLearner): greedy actions over the available actions, the TD targets (1-step or
// TD(lambda)), the Q-values of the taken actions and their mixing.
//
// Rows are time-major (core/nn/tensor.h): transition rows t*B + b for t < T, agent rows
// (t*B + b)*N + i over all T+1 slots. The loss mask is PyMARL's: mask_t = filled_t and no
// terminal step before t, so padding and post-terminal steps drop out.
//
// A value type reused across steps (Fill resizes, so a warmed-up batch shape allocates nothing);
// not thread-safe.
//
// Example:
//   LearnerBatch<float> b;
//   b.Fill(agent.layout(), agent_config, spec, episodes);
//   auto out = agent.Forward(tape, tape.InputRef(&b.x), tape.InputRef(&h0), b.max_t + 1, b.B,
//                            ExecutionMode::kDecentralized);
//   nn::Var<float> taken = TakenQValues(out.q, b);          // [T*B, N]
//   TdTargets(b, next_values, gamma, /*lambda=*/0.0, &y);   // y [T*B, 1]
#ifndef CADP_CORE_LEARNERS_LEARNER_BATCH_H_
#define CADP_CORE_LEARNERS_LEARNER_BATCH_H_

#include <vector>

#include "core/agents/agent_config.h"
#include "core/agents/agent_network.h"
#include "core/envs/episode_batch.h"
#include "core/envs/spec.h"
#include "core/mixers/mixer.h"
#include "core/nn/tape.h"

namespace cadp {

template <typename T>
struct LearnerBatch {
  int B = 0;      // episodes
  int max_t = 0;  // transitions per episode (T; slots are T + 1)
  int n_agents = 0;
  nn::Matrix<T> x;            // agent inputs [(T+1)*B*N, input_size]
  nn::Matrix<T> states_cur;   // [T*B, S]: the state at slot t of transition row t
  nn::Matrix<T> states_next;  // [T*B, S]: the state at slot t + 1
  nn::Matrix<T> avail;        // [(T+1)*B*N, A], 1 = available
  nn::Matrix<T> key_mask;     // [(T+1)*B*N, 1], 0 = dead (CADP with mask_dead_agents; else empty)
  nn::Matrix<T> mask;         // [T*B, 1] the loss mask
  nn::Matrix<T> reward;       // [T*B, 1]
  nn::Matrix<T> terminated;   // [T*B, 1]
  std::vector<int> actions;   // [T*B*N] the taken actions (padding: 0)

  // Writes every field from `batch`; CHECK-fails when its sizes differ from `spec`'s.
  void Fill(const AgentInputLayout& layout, const AgentConfig& agent, const EnvironmentSpec& spec,
            const EpisodeBatch& batch);
  nn::Index transitions() const { return static_cast<nn::Index>(max_t) * B; }
  // The agent network's key mask argument (nullptr when there is none).
  const nn::Matrix<T>* dead_key_mask() const { return key_mask.size() > 0 ? &key_mask : nullptr; }
};

// The agent's unroll over the batch's T+1 slots (time-major inputs x) from a zero hidden state,
// which *h0 holds (resized and zeroed; it must outlive the tape's pass), with the batch's key mask.
template <typename T>
typename AgentNetwork<T>::Output UnrollAgent(AgentNetwork<T>& agent, nn::Tape<T>& tape,
                                             const LearnerBatch<T>& batch, ExecutionMode mode,
                                             nn::Matrix<T>* h0);

// The first maximal available action of row r of q (avail 0/1 in q's shape); 0 for a row with
// nothing available (padding).
template <typename T>
int ArgmaxAvail(const nn::Matrix<T>& q, const nn::Matrix<T>& avail, nn::Index r);

// out[k] = ArgmaxAvail(q, avail, first + k) for k < count (out resized).
template <typename T>
void GreedyActions(const nn::Matrix<T>& q, const nn::Matrix<T>& avail, nn::Index first,
                   nn::Index count, std::vector<int>* out);

// Per-agent values [T*B, N] of `actions` ([T*B*N], agent rows) from Q-values [(T+1)*B*N, A]
// starting at agent row `first`: row r of the result holds q(first + r*N + i, actions[r*N + i]).
// On the tape (the gradient goes to the gathered entries).
template <typename T>
nn::Var<T> ChosenQValues(nn::Var<T> q, nn::Index first, const std::vector<int>& actions,
                         nn::Index transitions, int n_agents);

// The taken actions' Q-values [T*B, N] (slots 0..T-1).
template <typename T>
nn::Var<T> TakenQValues(nn::Var<T> q, const LearnerBatch<T>& batch) {
  return ChosenQValues(q, 0, batch.actions, batch.transitions(), batch.n_agents);
}

// The same gather off the tape, for target networks: out [T*B, N].
template <typename T>
void GatherChosen(const nn::Matrix<T>& q, nn::Index first, const std::vector<int>& actions,
                  nn::Index transitions, int n_agents, nn::Matrix<T>* out);

// TD targets y [T*B, C] from next_values [T*B, C] (row t*B + b holds the bootstrap value at slot
// t + 1): lambda 0 gives y_t = r_t + gamma (1 - terminated_t) next_t; lambda > 0 the TD(lambda)
// return G_t = r_t + gamma (1 - terminated_t) ((1 - lambda) next_t + lambda G_{t+1}), backwards
// per episode from its last valid slot L, where G_L uses next_L alone (docs/algorithms.md).
// Rows after L are 0.
template <typename T>
void TdTargets(const LearnerBatch<T>& batch, const nn::Matrix<T>& next_values, double gamma,
               double lambda, nn::Matrix<T>* y);

// What a mixer that reads the joint action (QPLEX) is given beside the values; reused per step.
template <typename T>
struct MixScratch {
  nn::Matrix<T> onehot;  // [R, N*A]
  nn::Matrix<T> max_qs;  // [R, N]
};

// Q_tot [R, 1] (and the mixer's loss terms) of per-agent values `chosen` [R, N] at `actions`
// ([R*N]) in `states` [R, S]. For a needs_actions() mixer, the joint action's one-hot and the
// greedy values max_a q(first + r*N + i, a) over avail's available actions are filled from
// q_values, whose agent row first + r*N + i belongs to transition row r.
template <typename T>
MixerOutput<T> MixChosen(Mixer<T>& mixer, nn::Tape<T>& tape, nn::Var<T> chosen,
                         const nn::Matrix<T>* states, const std::vector<int>& actions,
                         const nn::Matrix<T>& q_values, const nn::Matrix<T>& avail, nn::Index first,
                         MixScratch<T>* scratch);

// Column 0 of per-transition values [T*B, C] (time-major) as [B*T] episode-major values (index
// b*T + t), for tools and tests that read a batch's Q_tot.
template <typename T>
std::vector<double> EpisodeMajor(const nn::Matrix<T>& values, int episodes, int max_t);

// The mean of values(r, c) over the rows with mask(r, 0) != 0 and every column, summed in double
// in row order (a learner step's logged means); 0 when no row is valid.
template <typename T>
double MaskedAverage(const nn::Matrix<T>& values, const nn::Matrix<T>& mask);

}  // namespace cadp

#endif  // CADP_CORE_LEARNERS_LEARNER_BATCH_H_
