#include "core/learners/learner_batch.h"

#include <limits>

#include "core/nn/ops.h"
#include "core/util/logging.h"

namespace cadp {

using nn::Index;

template <typename T>
void LearnerBatch<T>::Fill(const AgentInputLayout& layout, const AgentConfig& agent,
                           const EnvironmentSpec& spec, const EpisodeBatch& batch) {
  const int N = spec.n_agents, A = spec.n_actions, S = spec.state_size;
  B = batch.batch_size;
  max_t = batch.max_t;
  n_agents = N;
  const int Tm = max_t;
  CADP_CHECK(B > 0 && Tm > 0) << "learner: empty batch";
  CADP_CHECK(batch.n_agents == N && batch.n_actions == A && batch.obs_size == spec.obs_size &&
             batch.state_size == S)
      << "learner: the batch's sizes differ from the environment spec";
  const size_t slots = static_cast<size_t>(Tm) + 1;
  CADP_CHECK(batch.obs.size() == B * slots * N * spec.obs_size &&
             batch.state.size() == B * slots * S &&
             batch.avail_actions.size() == B * slots * N * A &&
             batch.actions.size() == static_cast<size_t>(B) * Tm * N &&
             batch.reward.size() == static_cast<size_t>(B) * Tm &&
             batch.terminated.size() == static_cast<size_t>(B) * Tm &&
             batch.filled.size() == static_cast<size_t>(B) * Tm)
      << "learner: batch buffers do not match its sizes";
  BuildAgentInputs(layout, batch, &x);
  const Index TB = transitions();
  states_cur.resize(TB, S);
  states_next.resize(TB, S);
  avail.resize(static_cast<Index>(slots) * B * N, A);
  for (int t = 0; t <= Tm; ++t) {
    for (int b = 0; b < B; ++b) {
      const float* s = batch.state.data() + (static_cast<size_t>(b) * slots + t) * S;
      if (t < Tm) {
        for (int f = 0; f < S; ++f) states_cur(static_cast<Index>(t) * B + b, f) = s[f];
      }
      if (t > 0) {
        for (int f = 0; f < S; ++f) states_next(static_cast<Index>(t - 1) * B + b, f) = s[f];
      }
      for (int i = 0; i < N; ++i) {
        const uint8_t* av =
            batch.avail_actions.data() + ((static_cast<size_t>(b) * slots + t) * N + i) * A;
        const Index row = (static_cast<Index>(t) * B + b) * N + i;
        for (int a = 0; a < A; ++a) avail(row, a) = av[a] ? T(1) : T(0);
      }
    }
  }
  if (agent.kind == AgentKind::kCadp && agent.mask_dead_agents) {
    key_mask.resize(avail.rows(), 1);
    for (Index r = 0; r < avail.rows(); ++r) {
      bool other = false;
      for (int a = 1; a < A; ++a) other = other || avail(r, a) != T(0);
      key_mask(r, 0) = (other || avail(r, 0) == T(0)) ? T(1) : T(0);
    }
  } else {
    key_mask.resize(0, 0);
  }
  actions.resize(static_cast<size_t>(TB) * N);
  mask.resize(TB, 1);
  reward.resize(TB, 1);
  terminated.resize(TB, 1);
  for (int b = 0; b < B; ++b) {
    bool ended = false;
    for (int t = 0; t < Tm; ++t) {
      const size_t bt = static_cast<size_t>(b) * Tm + t;
      const Index row = static_cast<Index>(t) * B + b;
      mask(row, 0) = (batch.filled[bt] && !ended) ? T(1) : T(0);
      reward(row, 0) = batch.reward[bt];
      terminated(row, 0) = batch.terminated[bt] ? T(1) : T(0);
      if (batch.terminated[bt]) ended = true;
      for (int i = 0; i < N; ++i) {
        int a = batch.actions[bt * N + i];
        if (a < 0 || a >= A) a = 0;  // padding
        actions[row * N + i] = a;
      }
    }
  }
}

template <typename T>
typename AgentNetwork<T>::Output UnrollAgent(AgentNetwork<T>& agent, nn::Tape<T>& tape,
                                             const LearnerBatch<T>& batch, ExecutionMode mode,
                                             nn::Matrix<T>* h0) {
  h0->setZero(static_cast<Index>(batch.B) * batch.n_agents, agent.hidden_size());
  return agent.Forward(tape, tape.InputRef(&batch.x), tape.InputRef(h0), batch.max_t + 1, batch.B,
                       mode, batch.dead_key_mask());
}

template <typename T>
int ArgmaxAvail(const nn::Matrix<T>& q, const nn::Matrix<T>& avail, Index r) {
  int best = -1;
  T best_v = -std::numeric_limits<T>::infinity();
  for (Index a = 0; a < q.cols(); ++a) {
    if (avail(r, a) == T(0)) continue;
    if (best < 0 || q(r, a) > best_v) {
      best = static_cast<int>(a);
      best_v = q(r, a);
    }
  }
  return best < 0 ? 0 : best;  // a row with nothing available (padding) takes action 0
}

template <typename T>
void GreedyActions(const nn::Matrix<T>& q, const nn::Matrix<T>& avail, Index first, Index count,
                   std::vector<int>* out) {
  out->resize(static_cast<size_t>(count));
  for (Index k = 0; k < count; ++k) (*out)[k] = ArgmaxAvail(q, avail, first + k);
}

template <typename T>
nn::Var<T> ChosenQValues(nn::Var<T> q, Index first, const std::vector<int>& actions,
                         Index transitions, int n_agents) {
  return nn::Reshape(nn::GatherCols(nn::SliceRows(q, first, transitions * n_agents), actions),
                     transitions, n_agents);
}

template <typename T>
void GatherChosen(const nn::Matrix<T>& q, Index first, const std::vector<int>& actions,
                  Index transitions, int n_agents, nn::Matrix<T>* out) {
  out->resize(transitions, n_agents);
  for (Index r = 0; r < transitions * n_agents; ++r) {
    (*out)(r / n_agents, r % n_agents) = q(first + r, actions[r]);
  }
}

template <typename T>
void TdTargets(const LearnerBatch<T>& batch, const nn::Matrix<T>& next_values, double gamma_d,
               double lambda_d, nn::Matrix<T>* y) {
  const int B = batch.B, Tm = batch.max_t;
  const Index TB = batch.transitions(), C = next_values.cols();
  const T gamma = static_cast<T>(gamma_d);
  y->resize(TB, C);
  if (lambda_d == 0.0) {
    for (Index r = 0; r < TB; ++r) {
      for (Index c = 0; c < C; ++c) {
        (*y)(r, c) =
            batch.reward(r, 0) + gamma * (T(1) - batch.terminated(r, 0)) * next_values(r, c);
      }
    }
    return;
  }
  const T lambda = static_cast<T>(lambda_d);
  for (int b = 0; b < B; ++b) {
    int last = -1;
    for (int t = 0; t < Tm; ++t) {
      if (batch.mask(static_cast<Index>(t) * B + b, 0) != T(0)) last = t;
    }
    for (Index c = 0; c < C; ++c) {
      T g = 0;
      for (int t = Tm - 1; t >= 0; --t) {
        const Index r = static_cast<Index>(t) * B + b;
        if (t > last) {
          (*y)(r, c) = 0;
          continue;
        }
        const T next =
            t == last ? next_values(r, c) : (T(1) - lambda) * next_values(r, c) + lambda * g;
        g = batch.reward(r, 0) + gamma * (T(1) - batch.terminated(r, 0)) * next;
        (*y)(r, c) = g;
      }
    }
  }
}

template <typename T>
MixerOutput<T> MixChosen(Mixer<T>& mixer, nn::Tape<T>& tape, nn::Var<T> chosen,
                         const nn::Matrix<T>* states, const std::vector<int>& actions,
                         const nn::Matrix<T>& q_values, const nn::Matrix<T>& avail, Index first,
                         MixScratch<T>* scratch) {
  const Index R = chosen.rows(), N = chosen.cols(), A = q_values.cols();
  MixerInput<T> in;
  in.agent_qs = chosen;
  in.states = tape.InputRef(states);
  if (mixer.needs_actions()) {
    scratch->onehot.setZero(R, N * A);
    scratch->max_qs.resize(R, N);
    for (Index r = 0; r < R * N; ++r) {
      scratch->onehot(r / N, (r % N) * A + actions[r]) = T(1);
      scratch->max_qs(r / N, r % N) = q_values(first + r, ArgmaxAvail(q_values, avail, first + r));
    }
    in.actions_onehot = &scratch->onehot;
    in.max_agent_qs = &scratch->max_qs;
  }
  return mixer.Forward(tape, in);
}

template <typename T>
std::vector<double> EpisodeMajor(const nn::Matrix<T>& values, int episodes, int max_t) {
  std::vector<double> out(static_cast<size_t>(episodes) * max_t);
  for (int b = 0; b < episodes; ++b) {
    for (int t = 0; t < max_t; ++t) {
      out[static_cast<size_t>(b) * max_t + t] =
          static_cast<double>(values(static_cast<Index>(t) * episodes + b, 0));
    }
  }
  return out;
}

template <typename T>
double MaskedAverage(const nn::Matrix<T>& values, const nn::Matrix<T>& mask) {
  double sum = 0, count = 0;
  for (Index r = 0; r < values.rows(); ++r) {
    if (mask(r, 0) == T(0)) continue;
    for (Index c = 0; c < values.cols(); ++c) {
      sum += static_cast<double>(values(r, c));
      count += 1;
    }
  }
  return count > 0 ? sum / count : 0.0;
}

#define CADP_INSTANTIATE_LEARNER_BATCH(T)                                                      \
  template struct LearnerBatch<T>;                                                             \
  template typename AgentNetwork<T>::Output UnrollAgent(                                       \
      AgentNetwork<T>&, nn::Tape<T>&, const LearnerBatch<T>&, ExecutionMode, nn::Matrix<T>*);  \
  template int ArgmaxAvail(const nn::Matrix<T>&, const nn::Matrix<T>&, Index);                 \
  template void GreedyActions(const nn::Matrix<T>&, const nn::Matrix<T>&, Index, Index,        \
                              std::vector<int>*);                                              \
  template nn::Var<T> ChosenQValues(nn::Var<T>, Index, const std::vector<int>&, Index, int);   \
  template void GatherChosen(const nn::Matrix<T>&, Index, const std::vector<int>&, Index, int, \
                             nn::Matrix<T>*);                                                  \
  template void TdTargets(const LearnerBatch<T>&, const nn::Matrix<T>&, double, double,        \
                          nn::Matrix<T>*);                                                     \
  template MixerOutput<T> MixChosen(Mixer<T>&, nn::Tape<T>&, nn::Var<T>, const nn::Matrix<T>*, \
                                    const std::vector<int>&, const nn::Matrix<T>&,             \
                                    const nn::Matrix<T>&, Index, MixScratch<T>*);              \
  template std::vector<double> EpisodeMajor(const nn::Matrix<T>&, int, int);                   \
  template double MaskedAverage(const nn::Matrix<T>&, const nn::Matrix<T>&);

CADP_INSTANTIATE_LEARNER_BATCH(float)
CADP_INSTANTIATE_LEARNER_BATCH(double)

#undef CADP_INSTANTIATE_LEARNER_BATCH

}  // namespace cadp
