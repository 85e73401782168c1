// Fuzzes the policy-file readers (clients/cpp/npz.h, policy_file.h, decentralized_policy.h): the
// bytes a user hands cadp::DecentralizedPolicy::Load, from an np.savez zip down to the network
// built from its tensors. Input: the file's bytes.
// Properties: every reader answers OK or a documented error (INVALID_ARGUMENT, DATA_LOSS for a
// CRC mismatch, UNIMPLEMENTED for compressed members); arrays have as many elements as their
// shapes; a policy that loads acts, twice (the recurrent state carried), with greedy actions in
// range.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "clients/cpp/decentralized_policy.h"
#include "clients/cpp/npz.h"
#include "clients/cpp/policy_file.h"
#include "fuzz/check.h"

namespace {

bool Documented(const absl::Status& s) {
  return s.code() == absl::StatusCode::kInvalidArgument ||
         s.code() == absl::StatusCode::kDataLoss || s.code() == absl::StatusCode::kUnimplemented;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view bytes(reinterpret_cast<const char*>(data), size);
  auto arrays = cadp::ParseNpz(bytes, "<fuzz>");
  FUZZ_CHECK(arrays.ok() || Documented(arrays.status()), "%s", arrays.status().ToString().c_str());
  if (!arrays.ok()) return 0;
  for (const cadp::NpyArray& a : *arrays) {
    const size_t held = a.floats.size() + a.bytes.size() + a.ints.size();
    FUZZ_CHECK(static_cast<int64_t>(held) == a.size(), "array %s holds %zu of %lld elements",
               a.name.c_str(), held, static_cast<long long>(a.size()));
  }
  auto exported = cadp::ParsePolicyFile(bytes, "<fuzz>");
  FUZZ_CHECK(exported.ok() || Documented(exported.status()), "%s",
             exported.status().ToString().c_str());
  if (!exported.ok()) return 0;
  auto policy = cadp::DecentralizedPolicy::FromExport(*exported);
  FUZZ_CHECK(policy.ok() || policy.status().code() == absl::StatusCode::kInvalidArgument, "%s",
             policy.status().ToString().c_str());
  if (!policy.ok()) return 0;
  const int n = policy->n_agents(), o = policy->obs_size(), a = policy->n_actions();
  // Acting allocates per agent and action: a fuzzed layout may claim sizes no real map has.
  if (static_cast<int64_t>(n) * (o + a) > (int64_t{1} << 20)) return 0;
  std::vector<float> obs(static_cast<size_t>(n) * o, 0.5f);
  policy->Reset(1);
  for (int step = 0; step < 2; ++step) {
    auto actions = policy->Act(obs);
    FUZZ_CHECK(actions.ok() || actions.status().code() == absl::StatusCode::kInvalidArgument,
               "%s", actions.status().ToString().c_str());
    if (!actions.ok()) return 0;
    FUZZ_CHECK(static_cast<int>(actions->size()) == n, "%zu actions for %d agents",
               actions->size(), n);
    for (int32_t act : *actions) FUZZ_CHECK(act >= 0 && act < a, "action %d of %d", act, a);
  }
  return 0;
}
