#include "server/host_stream.h"

#include <memory>
#include <set>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/envs/remote/remote_env.h"
#include "core/util/logging.h"
#include "core/util/parallel.h"
#include "protos/tensor_codec.h"
#include "server/convert.h"
#include "server/grpc_status.h"
#include "server/handler.h"

namespace cadp {

absl::Status HostChannel::Call(const HostCommand& command, absl::Duration deadline,
                               HostReply* reply) {
  v1::HostEnvironmentsResponse message;
  v1::HostCommand* c = message.mutable_command();
  c->set_command_id(command.id);
  c->set_slot(command.slot);
  c->set_kind(command.kind == HostCommand::Kind::kReset ? v1::HOST_COMMAND_KIND_RESET
                                                        : v1::HOST_COMMAND_KIND_STEP);
  if (command.seed.has_value()) c->set_seed(*command.seed);
  c->mutable_actions()->Assign(command.actions.begin(), command.actions.end());

  Waiting w;
  w.id = command.id;
  w.reply = reply;
  const absl::Time until = absl::Now() + deadline;
  absl::MutexLock lock(&mu_);
  if (closed_) return absl::UnavailableError(close_reason_);
  if (command.slot < 0 || command.slot >= slots_) {
    return absl::UnavailableError(
        absl::StrCat("the connected host serves ", slots_, " slots, none numbered ", command.slot));
  }
  waiting_[command.slot] = &w;
  outgoing_.push_back(std::move(message));
  auto answered = [&w, this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return w.done || closed_; };
  mu_.AwaitWithDeadline(absl::Condition(&answered), until);
  auto it = waiting_.find(command.slot);
  if (it != waiting_.end() && it->second == &w) waiting_.erase(it);
  if (w.done) return w.status;
  if (closed_) return absl::UnavailableError(close_reason_);
  return absl::DeadlineExceededError("no reply in time");
}

absl::Status HostChannel::Deliver(const v1::HostReply& reply, const EnvironmentSpec& spec) {
  absl::MutexLock lock(&mu_);
  if (reply.slot() < 0 || reply.slot() >= slots_) {
    return absl::InvalidArgumentError(absl::StrCat("a reply for slot ", reply.slot(),
                                                   ", but this host has slots 0 to ", slots_ - 1));
  }
  auto it = waiting_.find(reply.slot());
  // A late reply (its command's deadline passed): the slot has faulted already; drop it.
  if (it == waiting_.end() || reply.command_id() < it->second->id) return absl::OkStatus();
  Waiting& w = *it->second;
  waiting_.erase(it);
  w.done = true;
  HostReply& r = *w.reply;
  r.command_id = reply.command_id();
  auto obs =
      DecodeFloatTensor(reply.observations(), {spec.n_agents, spec.obs_size}, "observations");
  auto state = DecodeFloatTensor(reply.state(), {spec.state_size}, "state");
  auto avail =
      DecodeMaskTensor(reply.avail_actions(), {spec.n_agents, spec.n_actions}, "avail_actions");
  for (const absl::Status& st : {obs.status(), state.status(), avail.status()}) {
    if (!st.ok()) {
      w.status = st;
      return absl::OkStatus();
    }
  }
  r.observations = std::move(*obs);
  r.state = std::move(*state);
  r.avail_actions = std::move(*avail);
  r.reward = reply.reward();
  r.terminated = reply.terminated();
  r.episode_limit = reply.episode_limit();
  r.info_values.assign(reply.info_values().begin(), reply.info_values().end());
  w.status = absl::OkStatus();
  return absl::OkStatus();
}

bool HostChannel::NextOutgoing(v1::HostEnvironmentsResponse* out) {
  absl::MutexLock lock(&mu_);
  auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return closed_ || (open_ && !outgoing_.empty());
  };
  mu_.Await(absl::Condition(&ready));
  if (closed_) return false;
  *out = std::move(outgoing_.front());
  outgoing_.pop_front();
  return true;
}

void HostChannel::Open(int slots, v1::HostEnvironmentsResponse first) {
  absl::MutexLock lock(&mu_);
  slots_ = slots;
  outgoing_.push_front(std::move(first));
  open_ = true;
}

void HostChannel::SetSlots(int slots) {
  absl::MutexLock lock(&mu_);
  slots_ = slots;
}

void HostChannel::Close(absl::string_view reason) {
  absl::MutexLock lock(&mu_);
  if (closed_) return;
  closed_ = true;
  close_reason_ = std::string(reason);
  outgoing_.clear();
}

bool HostChannel::closed() const {
  absl::MutexLock lock(&mu_);
  return closed_;
}

namespace {

using Request = v1::HostEnvironmentsRequest;
using Response = v1::HostEnvironmentsResponse;

class HostStream;

// The live streams, so that a draining server can end them (they never end by themselves).
struct LiveStreams {
  absl::Mutex mu;
  std::set<HostStream*> streams ABSL_GUARDED_BY(mu);
};

LiveStreams& Live() {
  static LiveStreams* live = new LiveStreams();
  return *live;
}

class HostStream final : public grpc::ServerBidiReactor<Request, Response> {
 public:
  explicit HostStream(const std::atomic<bool>* draining)
      : channel_(std::make_shared<HostChannel>()) {
    if (draining->load()) {
      Finish(grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down"));
      return;
    }
    {
      LiveStreams& live = Live();
      absl::MutexLock lock(&live.mu);
      live.streams.insert(this);
    }
    thread_ = std::thread([this] { WriteLoop(); });
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      End(absl::OkStatus(), "the host's stream ended (it closed it or disconnected)");
      return;
    }
    absl::Status st;
    if (!registered_) {
      st = Register();
    } else if (request_.has_reply()) {
      st = channel_->Deliver(request_.reply(), spec_);
    } else {
      st = absl::InvalidArgumentError(
          "after the registration a host sends only replies (HostEnvironmentsRequest.reply)");
    }
    if (!st.ok()) {
      End(st, absl::StrCat("the host's stream was ended: ", st.message()));
      return;
    }
    StartRead(&request_);
  }

  void OnWriteDone(bool ok) override {
    absl::MutexLock lock(&mu_);
    writing_ = false;
    if (!ok) write_failed_ = true;
  }

  void OnCancel() override {
    End(absl::CancelledError("cancelled"), "the host's stream was cancelled");
  }

  void OnDone() override {
    {
      LiveStreams& live = Live();
      absl::MutexLock lock(&live.mu);
      live.streams.erase(this);
    }
    JoinOrDetach(thread_);  // not started when the server was draining
    delete this;
  }

  // Ends the stream: the first status is the one the call finishes with.
  void End(const absl::Status& status, absl::string_view reason) {
    {
      absl::MutexLock lock(&mu_);
      if (!ended_) {
        ended_ = true;
        end_status_ = status;
      }
    }
    channel_->Close(reason);
  }

 private:
  absl::Status Register() {
    if (!request_.has_registration()) {
      return absl::InvalidArgumentError(
          "the first message of HostEnvironments must be a registration");
    }
    const v1::HostRegistration& p = request_.registration();
    HostRegistration reg;
    reg.name = p.scenario();
    reg.description = p.description();
    reg.spec = FromProto(p.spec());
    reg.slots = p.slots();
    reg.seeded_resets = p.seeded_resets();
    if (p.command_timeout_ms() != 0) {
      reg.command_timeout = absl::Milliseconds(p.command_timeout_ms());
    }
    // Slots first: a listener (a paused run resuming) may send commands before AttachHost
    // returns; they wait in the channel until Open puts the acknowledgement before them.
    channel_->SetSlots(std::max(0, std::min(reg.slots, kMaxHostSlots)));
    auto attached = AttachHost(std::move(reg), channel_);
    if (!attached.ok()) return attached.status();
    registered_ = true;
    spec_ = (*attached)->registration().spec;
    Response first;
    v1::HostRegistered* r = first.mutable_registered();
    r->set_scenario((*attached)->registration().name);
    ToProto(spec_, r->mutable_spec());
    CADP_LOG(INFO) << "host registered " << (*attached)->registration().name << " with "
                   << (*attached)->registration().slots << " slots";
    channel_->Open((*attached)->registration().slots, std::move(first));
    std::unique_ptr<HostAttachment> late;
    {
      absl::MutexLock lock(&mu_);
      if (channel_->closed()) {
        late = std::move(*attached);  // cancelled meanwhile: detach at once, outside the lock
      } else {
        attachment_ = std::move(*attached);
      }
    }
    return absl::OkStatus();
  }

  void WriteLoop() {
    SetCurrentThreadName("cadp-host");
    Response message;
    while (channel_->NextOutgoing(&message)) {
      {
        absl::MutexLock lock(&mu_);
        writing_ = true;
      }
      StartWrite(&message);  // never under mu_: OnWriteDone takes it
      absl::MutexLock lock(&mu_);
      auto done = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return !writing_; };
      mu_.Await(absl::Condition(&done));
      if (write_failed_) break;
    }
    std::unique_ptr<HostAttachment> attachment;
    grpc::Status end;
    {
      absl::MutexLock lock(&mu_);
      attachment = std::move(attachment_);
      if (write_failed_ && !ended_) {
        ended_ = true;
        end_status_ = absl::UnavailableError("a write to the host failed");
      }
      end = ToGrpcStatus(end_status_);
    }
    channel_->Close("the host's stream ended (a write to it failed)");
    if (attachment != nullptr) {
      CADP_LOG(INFO) << "host of " << attachment->registration().name << " left";
    }
    attachment.reset();  // the scenario leaves the registry; its environments wait for a host
    Finish(end);         // the last statement: OnDone may delete this right after
  }

  std::shared_ptr<HostChannel> channel_;
  Request request_;
  bool registered_ = false;  // read side only
  EnvironmentSpec spec_;     // read side only, set by Register
  std::thread thread_;
  absl::Mutex mu_;
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool write_failed_ ABSL_GUARDED_BY(mu_) = false;
  bool ended_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status end_status_ ABSL_GUARDED_BY(mu_);
  std::unique_ptr<HostAttachment> attachment_ ABSL_GUARDED_BY(mu_);
};

}  // namespace

grpc::ServerBidiReactor<v1::HostEnvironmentsRequest, v1::HostEnvironmentsResponse>* StartHostStream(
    const std::atomic<bool>* draining) {
  return new HostStream(draining);
}

void EndHostStreams() {
  LiveStreams& live = Live();
  absl::MutexLock lock(&live.mu);  // a stream leaves the set in OnDone, before it is deleted
  for (HostStream* stream : live.streams) {
    stream->End(absl::UnavailableError("server is shutting down"), "the server is shutting down");
  }
}

}  // namespace cadp
