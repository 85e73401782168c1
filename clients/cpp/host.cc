#include "clients/cpp/host.h"

#include <exception>
#include <utility>

#include "absl/strings/str_cat.h"
#include "protos/tensor_codec.h"

namespace cadp {
namespace {

absl::Status StatusOf(const grpc::Status& s) {
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()), s.error_message());
}

}  // namespace

absl::StatusOr<std::unique_ptr<EnvironmentHost>> Host(
    Client& client, const HostOptions& options,
    const std::function<std::unique_ptr<HostedEnvironment>()>& factory) {
  if (options.slots < 1) return absl::InvalidArgumentError("slots must be at least 1");
  std::unique_ptr<EnvironmentHost> host(new EnvironmentHost());
  host->seeded_resets_ = options.seeded_resets;
  for (int i = 0; i < options.slots; ++i) host->envs_.push_back(factory());
  host->context_ = client.NewContext(absl::InfiniteDuration());
  host->stream_ = client.environment_stub().HostEnvironments(host->context_.get());
  v1::HostEnvironmentsRequest first;
  v1::HostRegistration* r = first.mutable_registration();
  r->set_scenario(options.name);
  r->set_description(options.description);
  *r->mutable_spec() = options.spec;
  r->set_slots(options.slots);
  r->set_seeded_resets(options.seeded_resets);
  r->set_command_timeout_ms(
      static_cast<int32_t>(absl::ToInt64Milliseconds(options.command_timeout)));
  v1::HostEnvironmentsResponse ack;
  if (!host->stream_->Write(first) || !host->stream_->Read(&ack) || !ack.has_registered()) {
    host->stream_->WritesDone();
    const grpc::Status st = host->stream_->Finish();
    {
      absl::MutexLock lock(&host->mu_);
      host->finished_ = true;  // nothing left for the destructor to end
    }
    return st.ok() ? absl::UnavailableError("the server ended the stream without a registration")
                   : StatusOf(st);
  }
  host->spec_ = ack.registered().spec();
  host->thread_ = std::thread([h = host.get()] { h->Serve(); });
  return host;
}

void EnvironmentHost::Serve() {
  const v1::EnvironmentSpec& s = spec_;
  const int64_t n = s.n_agents();
  v1::HostEnvironmentsResponse in;
  absl::Status failure;
  while (stream_->Read(&in)) {
    if (!in.has_command()) continue;
    const v1::HostCommand& c = in.command();
    if (c.slot() < 0 || c.slot() >= static_cast<int>(envs_.size())) {
      failure = absl::InternalError(absl::StrCat("the server sent a command for slot ", c.slot()));
      break;
    }
    HostedEnvironment& env = *envs_[c.slot()];
    v1::HostEnvironmentsRequest out;
    v1::HostReply* r = out.mutable_reply();
    r->set_command_id(c.command_id());
    r->set_slot(c.slot());
    try {
      if (c.kind() == v1::HOST_COMMAND_KIND_RESET) {
        env.Reset(seeded_resets_ && c.has_seed() ? std::optional<uint64_t>(c.seed())
                                                 : std::nullopt);
      } else {
        const HostedStep step = env.Step({c.actions().begin(), c.actions().end()});
        r->set_reward(step.reward);
        r->set_terminated(step.terminated);
        r->set_episode_limit(step.episode_limit);
        r->mutable_info_values()->Assign(step.info_values.begin(), step.info_values.end());
      }
      // Shaped as the spec says; a wrong size goes as it is, and the server names it.
      const std::vector<float> obs = env.Observations(), state = env.State();
      const std::vector<uint8_t> avail = env.AvailActions();
      const bool obs_ok = static_cast<int64_t>(obs.size()) == n * s.obs_size();
      const bool avail_ok = static_cast<int64_t>(avail.size()) == n * s.n_actions();
      EncodeTensor(absl::MakeConstSpan(obs),
                   obs_ok ? std::vector<int64_t>{n, s.obs_size()}
                          : std::vector<int64_t>{static_cast<int64_t>(obs.size())},
                   v1::TENSOR_ENCODING_BYTES, r->mutable_observations());
      EncodeTensor(absl::MakeConstSpan(state), {static_cast<int64_t>(state.size())},
                   v1::TENSOR_ENCODING_BYTES, r->mutable_state());
      EncodeTensor(absl::MakeConstSpan(avail),
                   avail_ok ? std::vector<int64_t>{n, s.n_actions()}
                            : std::vector<int64_t>{static_cast<int64_t>(avail.size())},
                   v1::TENSOR_ENCODING_BYTES, r->mutable_avail_actions());
    } catch (const std::exception& e) {
      failure = absl::AbortedError(
          absl::StrCat("slot ", c.slot(), ": the environment threw: ", e.what()));
      break;
    }
    absl::MutexLock lock(&mu_);
    if (writes_done_ || !stream_->Write(out)) break;
    ++commands_;
  }
  if (!failure.ok()) context_->TryCancel();  // the server's slots fault at once
  {
    absl::MutexLock lock(&mu_);
    if (!writes_done_) {
      writes_done_ = true;
      stream_->WritesDone();
    }
  }
  while (stream_->Read(&in)) {
  }
  const grpc::Status st = stream_->Finish();
  absl::MutexLock lock(&mu_);
  finished_ = true;
  status_ = !failure.ok()                                                 ? failure
            : (st.ok() || st.error_code() == grpc::StatusCode::CANCELLED) ? absl::OkStatus()
                                                                          : StatusOf(st);
}

void EnvironmentHost::Close() {
  {
    absl::MutexLock lock(&mu_);
    if (!writes_done_ && !finished_) {
      writes_done_ = true;
      stream_->WritesDone();  // the server ends the stream; Serve's Read returns false
    }
  }
  if (thread_.joinable()) thread_.join();
}

absl::Status EnvironmentHost::Wait() {
  if (thread_.joinable()) thread_.join();
  absl::MutexLock lock(&mu_);
  return status_;
}

int64_t EnvironmentHost::commands() const {
  absl::MutexLock lock(&mu_);
  return commands_;
}

EnvironmentHost::~EnvironmentHost() { Close(); }

}  // namespace cadp
