#include "server/training_service.h"

#include <string>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "core/runtime/presets.h"
#include "core/util/parallel.h"
#include "core/util/status_macros.h"
#include "google/protobuf/util/json_util.h"
#include "protos/tensor_codec.h"
#include "server/convert.h"
#include "server/handler.h"

namespace cadp {
namespace {

namespace pbu = google::protobuf::util;

// core RunConfig <-> proto RunConfig through their shared JSON form (field names, enum names).
absl::Status JsonToProto(const Json& json, google::protobuf::Message* out) {
  pbu::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto st = pbu::JsonStringToMessage(json.Dump(), out, options);
  if (!st.ok()) return absl::InternalError(absl::StrCat("config conversion: ", st.ToString()));
  return absl::OkStatus();
}

v1::Phase PhaseToProto(Phase p) {
  return p == Phase::kPruning ? v1::PHASE_PRUNING : v1::PHASE_ADVISING;
}

void MetricsToProto(const Json& record, v1::MetricPoint* out) {
  out->set_t_env(static_cast<int64_t>(record["t_env"].number()));
  out->set_episode(static_cast<int64_t>(record["episode"].number()));
  out->set_phase(record["phase"].string() == "pruning" ? v1::PHASE_PRUNING : v1::PHASE_ADVISING);
  for (const auto& [key, value] : record.members()) {
    if (value.type() == Json::Type::kNumber && key != "t_env" && key != "episode") {
      (*out->mutable_values())[key] = value.number();
    }
  }
}

v1::ExecutionMode ModeToProto(ExecutionMode m) {
  return m == ExecutionMode::kCentralized ? v1::EXECUTION_MODE_CENTRALIZED
                                          : v1::EXECUTION_MODE_DECENTRALIZED;
}

void EventToProto(const std::string& run_id, const RunEvent& e, v1::RunEvent* out) {
  out->set_run_id(run_id);
  out->set_sequence(e.sequence);
  out->set_t_env(e.t_env);
  switch (e.kind) {
    case RunEvent::Kind::kProgress: {
      v1::RunProgress* p = out->mutable_progress();
      MetricsToProto(e.data, p->mutable_metrics());
      p->set_epsilon(e.data["epsilon"].number());
      break;
    }
    case RunEvent::Kind::kEvaluation: {
      v1::EvaluationResult* r = out->mutable_evaluation();
      r->set_mode(e.data["mode"].string() == "EXECUTION_MODE_CENTRALIZED"
                      ? v1::EXECUTION_MODE_CENTRALIZED
                      : v1::EXECUTION_MODE_DECENTRALIZED);
      r->set_episodes(static_cast<int>(e.data["episodes"].number()));
      r->set_battle_won_mean(e.data["battle_won_mean"].number());
      r->set_return_mean(e.data["return_mean"].number());
      r->set_episode_length_mean(e.data["episode_length_mean"].number());
      break;
    }
    case RunEvent::Kind::kPhaseChange:
      out->mutable_phase_change()->set_phase(
          e.data["phase"].string() == "PHASE_PRUNING" ? v1::PHASE_PRUNING : v1::PHASE_ADVISING);
      out->mutable_phase_change()->set_manual(e.data["manual"].boolean());
      break;
    case RunEvent::Kind::kCheckpoint:
      out->mutable_checkpoint()->set_t_env(static_cast<int64_t>(e.data["t_env"].number()));
      out->mutable_checkpoint()->set_path(e.data["path"].string());
      break;
    case RunEvent::Kind::kFinished: {
      v1::RunState state;
      v1::RunState_Parse(e.data["state"].string(), &state);
      out->mutable_finished()->set_state(state);
      break;
    }
    case RunEvent::Kind::kFailed:
      out->mutable_failed()->set_error(e.data["error"].string());
      break;
  }
}

// Events a WatchRun stream copies out of the run's log at a time.
constexpr size_t kEventsPerSlice = 64;

// Streams a run's events from a thread of its own (reactions stay fast; one write in flight).
class WatchReactor : public grpc::ServerWriteReactor<v1::RunEvent> {
 public:
  WatchReactor(std::shared_ptr<Run> run, int64_t from) : run_(std::move(run)), next_(from) {
    thread_ = std::thread([this] { Loop(); });
  }
  void OnWriteDone(bool ok) override {
    absl::MutexLock lock(&mu_);
    writing_ = false;
    if (!ok) cancelled_ = true;
  }
  void OnCancel() override {
    absl::MutexLock lock(&mu_);
    cancelled_ = true;
  }
  void OnDone() override {
    JoinOrDetach(thread_);
    delete this;
  }

 private:
  // Returns when the run has finished and every event was written, or the client went away.
  void Loop() {
    SetCurrentThreadName("cadp-watch");
    const std::string run_id = run_->status().run_id;
    grpc::Status end = grpc::Status(grpc::StatusCode::CANCELLED, "watch cancelled");
    while (!Cancelled()) {
      bool finished = false;
      // In slices: a stream replaying a long history from the start holds one slice at a time
      // (a whole copy per stream grew the server's memory with the run's age times the streams).
      std::vector<RunEvent> events =
          run_->Events(next_, absl::Milliseconds(250), &finished, kEventsPerSlice);
      for (const RunEvent& e : events) {
        if (Cancelled()) break;
        message_.Clear();
        EventToProto(run_id, e, &message_);
        {
          absl::MutexLock lock(&mu_);
          writing_ = true;
        }
        StartWrite(&message_);  // never under mu_: OnWriteDone takes it
        absl::MutexLock lock(&mu_);
        auto done = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return !writing_ || cancelled_; };
        mu_.Await(absl::Condition(&done));
        next_ = e.sequence + 1;
      }
      if (finished && events.empty()) {
        end = grpc::Status::OK;
        break;
      }
    }
    Finish(end);  // the last statement: OnDone may delete this right after
  }

  bool Cancelled() {
    absl::MutexLock lock(&mu_);
    return cancelled_;
  }

  std::shared_ptr<Run> run_;
  int64_t next_;
  absl::Mutex mu_;
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  v1::RunEvent message_;
  std::thread thread_;
};

class FailedStream : public grpc::ServerWriteReactor<v1::RunEvent> {
 public:
  explicit FailedStream(const grpc::Status& status) { Finish(status); }
  void OnDone() override { delete this; }
};

absl::StatusOr<Phase> PhaseFromProto(v1::Phase p) {
  if (p == v1::PHASE_ADVISING) return Phase::kAdvising;
  if (p == v1::PHASE_PRUNING) return Phase::kPruning;
  return absl::InvalidArgumentError("phase must be PHASE_ADVISING or PHASE_PRUNING");
}

}  // namespace

absl::Status RunConfigFromProto(const v1::RunConfig& proto, Json* out) {
  pbu::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  std::string text;
  const auto st = pbu::MessageToJsonString(proto, &text, options);
  if (!st.ok()) return absl::InvalidArgumentError(absl::StrCat("config: ", st.ToString()));
  ASSIGN_OR_RETURN(*out, Json::Parse(text));
  return absl::OkStatus();
}

void RunToProto(const Run& run, v1::Run* out) {
  const RunStatus s = run.status();
  out->set_run_id(s.run_id);
  out->set_preset(s.preset);
  JsonToProto(RunConfigToJson(run.config()), out->mutable_config()).IgnoreError();
  v1::RunState state;
  v1::RunState_Parse(RunStateName(s.state), &state);
  out->set_state(state);
  out->set_phase(PhaseToProto(s.phase));
  out->set_phase_manual(s.phase_manual);
  out->set_t_env(s.t_env);
  out->set_episode(s.episode);
  out->set_created_at(s.created_at);
  out->set_error(s.error);
  out->set_latest_checkpoint_t_env(s.latest_checkpoint_t_env);
  if (s.latest_metrics.is_object()) MetricsToProto(s.latest_metrics, out->mutable_latest_metrics());
  ToProto(run.spec(), out->mutable_spec());
}

grpc::ServerUnaryReactor* TrainingServiceImpl::ListPresets(grpc::CallbackServerContext* ctx,
                                                           const v1::ListPresetsRequest*,
                                                           v1::ListPresetsResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    for (const PresetInfo& info : cadp::ListPresets()) {
      ASSIGN_OR_RETURN(RunConfig config, PresetConfig(info.name, ""));
      v1::Preset* p = response->add_presets();
      p->set_name(info.name);
      p->set_description(info.description);
      Json json = RunConfigToJson(config);
      json.Set("scenario", Json());  // presets fix no scenario
      RETURN_IF_ERROR(JsonToProto(json, p->mutable_config()));
    }
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* TrainingServiceImpl::CreateRun(grpc::CallbackServerContext* ctx,
                                                         const v1::CreateRunRequest* request,
                                                         v1::CreateRunResponse* response) {
  return HandleAsync(ctx, draining_, executor_, [=, this]() -> absl::Status {
    Json partial;
    RETURN_IF_ERROR(RunConfigFromProto(request->config(), &partial));
    std::map<std::string, std::string> overrides(request->overrides().begin(),
                                                 request->overrides().end());
    ASSIGN_OR_RETURN(auto run,
                     runs_->Create(request->preset(), partial, overrides, request->start()));
    RunToProto(*run, response->mutable_run());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* TrainingServiceImpl::GetRun(grpc::CallbackServerContext* ctx,
                                                      const v1::GetRunRequest* request,
                                                      v1::GetRunResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(auto run, runs_->Get(request->run_id()));
    RunToProto(*run, response->mutable_run());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* TrainingServiceImpl::ListRuns(grpc::CallbackServerContext* ctx,
                                                        const v1::ListRunsRequest*,
                                                        v1::ListRunsResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    for (const auto& run : runs_->List()) RunToProto(*run, response->add_runs());
    return absl::OkStatus();
  });
}

// Pause, stop and the like wait for the run's worker: run them off the callback threads.
#define CADP_RUN_ACTION(Method, action)                                                     \
  grpc::ServerUnaryReactor* TrainingServiceImpl::Method(grpc::CallbackServerContext* ctx,   \
                                                        const v1::Method##Request* request, \
                                                        v1::Method##Response* response) {   \
    return HandleAsync(ctx, draining_, executor_, [=, this]() -> absl::Status {             \
      ASSIGN_OR_RETURN(auto run, runs_->Get(request->run_id()));                            \
      RETURN_IF_ERROR(action);                                                              \
      RunToProto(*run, response->mutable_run());                                            \
      return absl::OkStatus();                                                              \
    });                                                                                     \
  }
CADP_RUN_ACTION(StartRun, runs_->Start(request->run_id()))
CADP_RUN_ACTION(PauseRun, run->Pause())
CADP_RUN_ACTION(ResumeRun, runs_->Resume(request->run_id()))
CADP_RUN_ACTION(StopRun, run->Stop())
CADP_RUN_ACTION(RestoreRun, run->Restore(request->t_env()))
#undef CADP_RUN_ACTION

grpc::ServerUnaryReactor* TrainingServiceImpl::SetPhase(grpc::CallbackServerContext* ctx,
                                                        const v1::SetPhaseRequest* request,
                                                        v1::SetPhaseResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(auto run, runs_->Get(request->run_id()));
    ASSIGN_OR_RETURN(Phase phase, PhaseFromProto(request->phase()));
    RETURN_IF_ERROR(run->SetPhase(phase));
    RunToProto(*run, response->mutable_run());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* TrainingServiceImpl::Evaluate(grpc::CallbackServerContext* ctx,
                                                        const v1::EvaluateRequest* request,
                                                        v1::EvaluateResponse* response) {
  return HandleAsync(ctx, draining_, executor_, [=, this]() -> absl::Status {
    ASSIGN_OR_RETURN(auto run, runs_->Get(request->run_id()));
    std::vector<ExecutionMode> modes;
    for (int m : request->modes()) {
      if (m == v1::EXECUTION_MODE_CENTRALIZED) {
        modes.push_back(ExecutionMode::kCentralized);
      } else if (m == v1::EXECUTION_MODE_DECENTRALIZED) {
        modes.push_back(ExecutionMode::kDecentralized);
      } else {
        return absl::InvalidArgumentError(
            "modes: use EXECUTION_MODE_CENTRALIZED or _DECENTRALIZED");
      }
    }
    ASSIGN_OR_RETURN(auto results, run->Evaluate(modes, request->episodes(), request->record()));
    const int n = run->spec().n_agents;
    for (const EvaluationResult& r : results) {
      v1::EvaluationResult* p = response->add_results();
      p->set_mode(ModeToProto(r.mode));
      p->set_episodes(r.episodes);
      p->set_battle_won_mean(r.battle_won_mean);
      p->set_return_mean(r.return_mean);
      p->set_episode_length_mean(r.episode_length_mean);
      for (const EpisodeTrace& t : r.traces) {
        v1::RecordedEpisode* e = p->add_recorded();
        for (const Frame& f : t.frames) ToProto(f, e->add_frames());
        e->mutable_actions()->Assign(t.actions.begin(), t.actions.end());
        const int64_t steps = n > 0 ? static_cast<int64_t>(t.actions.size()) / n : 0;
        if (!t.confidence.empty() && steps > 0) {
          const int64_t heads = static_cast<int64_t>(t.confidence.size()) / (steps * n * n);
          EncodeTensor(absl::MakeConstSpan(t.confidence), {steps, heads, n, n}, request->encoding(),
                       e->mutable_attention());
        }
      }
    }
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* TrainingServiceImpl::GetMetrics(grpc::CallbackServerContext* ctx,
                                                          const v1::GetMetricsRequest* request,
                                                          v1::GetMetricsResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(auto run, runs_->Get(request->run_id()));
    if (request->limit() < 0) return absl::InvalidArgumentError("limit must not be negative");
    for (const Json& record : run->Metrics(request->since_t_env(), request->limit())) {
      MetricsToProto(record, response->add_points());
    }
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* TrainingServiceImpl::SaveCheckpoint(
    grpc::CallbackServerContext* ctx, const v1::SaveCheckpointRequest* request,
    v1::SaveCheckpointResponse* response) {
  return HandleAsync(ctx, draining_, executor_, [=, this]() -> absl::Status {
    ASSIGN_OR_RETURN(auto run, runs_->Get(request->run_id()));
    ASSIGN_OR_RETURN(int64_t t_env, run->SaveCheckpoint());
    response->mutable_checkpoint()->set_t_env(t_env);
    response->mutable_checkpoint()->set_path(
        absl::StrCat(run->run_dir(), "/checkpoints/", t_env, ".ckpt"));
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* TrainingServiceImpl::DeleteRun(grpc::CallbackServerContext* ctx,
                                                         const v1::DeleteRunRequest* request,
                                                         v1::DeleteRunResponse*) {
  return HandleAsync(ctx, draining_, executor_,
                     [=, this]() -> absl::Status { return runs_->Delete(request->run_id()); });
}

grpc::ServerWriteReactor<v1::RunEvent>* TrainingServiceImpl::WatchRun(
    grpc::CallbackServerContext*, const v1::WatchRunRequest* request) {
  if (draining_->load()) {
    return new FailedStream(grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down"));
  }
  auto run = runs_->Get(request->run_id());
  if (!run.ok()) return new FailedStream(ToGrpcStatus(run.status()));
  const int64_t from = request->from_start() ? 0 : (*run)->NextEventSequence();
  return new WatchReactor(*run, from);
}

}  // namespace cadp
