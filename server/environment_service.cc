#include "server/environment_service.h"

#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "core/envs/registry.h"
#include "core/util/status_macros.h"
#include "server/convert.h"
#include "server/grpc_status.h"
#include "server/handler.h"
#include "server/host_stream.h"

namespace cadp {
namespace {

std::vector<std::string> Ids(const google::protobuf::RepeatedPtrField<std::string>& ids) {
  return {ids.begin(), ids.end()};
}

}  // namespace

grpc::ServerUnaryReactor* EnvironmentServiceImpl::ListScenarios(
    grpc::CallbackServerContext* ctx, const v1::ListScenariosRequest* request,
    v1::ListScenariosResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    for (const ScenarioInfo& info : cadp::ListScenarios()) {
      if (!absl::StartsWith(info.name, request->prefix())) continue;
      v1::Scenario* s = response->add_scenarios();
      if (info.spec.has_value()) {  // a hosted scenario: making one would take a host's slot
        ToProto(*info.spec, s->mutable_spec());
      } else {
        ASSIGN_OR_RETURN(auto env, MakeEnvironment(info.name, EnvironmentOptions(), 0));
        ToProto(env->spec(), s->mutable_spec());
      }
      s->set_name(info.name);
      s->set_description(info.description);
      for (const OptionInfo& o : info.options) {
        v1::ScenarioOption* p = s->add_options();
        p->set_name(o.name);
        p->set_default_value(o.default_value);
        p->set_description(o.description);
      }
    }
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* EnvironmentServiceImpl::CreateEnvironments(
    grpc::CallbackServerContext* ctx, const v1::CreateEnvironmentsRequest* request,
    v1::CreateEnvironmentsResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    if (request->count() < 0) {
      return absl::InvalidArgumentError("count must not be negative (0 means 1)");
    }
    std::map<std::string, std::string> options(request->options().begin(),
                                               request->options().end());
    ASSIGN_OR_RETURN(
        auto created,
        pool_->Create(request->scenario(), request->count() == 0 ? 1 : request->count(),
                      request->seed(), options, request->record_frames()));
    response->mutable_env_ids()->Assign(created.env_ids.begin(), created.env_ids.end());
    ToProto(created.spec, response->mutable_spec());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* EnvironmentServiceImpl::ResetEnvironments(
    grpc::CallbackServerContext* ctx, const v1::ResetEnvironmentsRequest* request,
    v1::ResetEnvironmentsResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    std::vector<uint64_t> seeds(request->seeds().begin(), request->seeds().end());
    ASSIGN_OR_RETURN(EnvironmentBatchData batch, pool_->Reset(Ids(request->env_ids()), seeds));
    ToProto(batch, request->encoding(), response->mutable_batch());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* EnvironmentServiceImpl::StepEnvironments(
    grpc::CallbackServerContext* ctx, const v1::StepEnvironmentsRequest* request,
    v1::StepEnvironmentsResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(
        EnvironmentBatchData batch,
        pool_->Step(Ids(request->env_ids()),
                    absl::MakeConstSpan(request->actions().data(), request->actions().size())));
    ToProto(batch, request->encoding(), response->mutable_batch());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* EnvironmentServiceImpl::GetFrames(grpc::CallbackServerContext* ctx,
                                                            const v1::GetFramesRequest* request,
                                                            v1::GetFramesResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(auto frames, pool_->Frames(request->env_id()));
    for (const Frame& f : frames.first) ToProto(f, response->add_frames());
    response->set_episode_ended(frames.second);
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* EnvironmentServiceImpl::GetEnvironmentStats(
    grpc::CallbackServerContext* ctx, const v1::GetEnvironmentStatsRequest* request,
    v1::GetEnvironmentStatsResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(auto listings, pool_->List(Ids(request->env_ids())));
    EnvironmentCounters total;
    for (const EnvironmentListing& l : listings) {
      v1::EnvironmentStats* s = response->add_stats();
      ToProto(l.counters, s);
      s->set_env_id(l.env_id);
      s->set_scenario(l.scenario);
      total.episodes += l.counters.episodes;
      total.wins += l.counters.wins;
      total.return_sum += l.counters.return_sum;
      total.steps += l.counters.steps;
    }
    ToProto(total, response->mutable_total());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* EnvironmentServiceImpl::ListEnvironments(
    grpc::CallbackServerContext* ctx, const v1::ListEnvironmentsRequest*,
    v1::ListEnvironmentsResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(auto listings, pool_->List({}));
    for (const EnvironmentListing& l : listings) {
      v1::EnvironmentInfo* e = response->add_environments();
      e->set_env_id(l.env_id);
      e->set_scenario(l.scenario);
      e->set_seed(l.seed);
      e->mutable_options()->insert(l.options.begin(), l.options.end());
      e->set_record_frames(l.record_frames);
      e->set_episode_step(l.episode_step);
      e->set_needs_reset(l.needs_reset);
    }
    response->set_max_environments(pool_->max_environments());
    return absl::OkStatus();
  });
}

grpc::ServerUnaryReactor* EnvironmentServiceImpl::CloseEnvironments(
    grpc::CallbackServerContext* ctx, const v1::CloseEnvironmentsRequest* request,
    v1::CloseEnvironmentsResponse* response) {
  return Handle(ctx, draining_, [&]() -> absl::Status {
    ASSIGN_OR_RETURN(int closed, pool_->Close(Ids(request->env_ids())));
    response->set_closed(closed);
    return absl::OkStatus();
  });
}

grpc::ServerBidiReactor<v1::HostEnvironmentsRequest, v1::HostEnvironmentsResponse>*
EnvironmentServiceImpl::HostEnvironments(grpc::CallbackServerContext*) {
  return StartHostStream(draining_);
}

}  // namespace cadp
