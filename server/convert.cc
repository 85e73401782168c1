#include "server/convert.h"

#include "protos/tensor_codec.h"

namespace cadp {

void ToProto(const EnvironmentSpec& spec, v1::EnvironmentSpec* out) {
  out->set_n_agents(spec.n_agents);
  out->set_n_actions(spec.n_actions);
  out->set_obs_size(spec.obs_size);
  out->set_state_size(spec.state_size);
  out->set_episode_limit(spec.episode_limit);
  out->set_unit_dim(spec.unit_dim);
  out->mutable_step_info_keys()->Assign(spec.step_info_keys.begin(), spec.step_info_keys.end());
  out->set_win_key(spec.win_key);
  out->mutable_obs_feature_names()->Assign(spec.obs_feature_names.begin(),
                                           spec.obs_feature_names.end());
  out->mutable_state_feature_names()->Assign(spec.state_feature_names.begin(),
                                             spec.state_feature_names.end());
  out->mutable_action_names()->Assign(spec.action_names.begin(), spec.action_names.end());
}

EnvironmentSpec FromProto(const v1::EnvironmentSpec& p) {
  EnvironmentSpec s;
  s.n_agents = p.n_agents();
  s.n_actions = p.n_actions();
  s.obs_size = p.obs_size();
  s.state_size = p.state_size();
  s.episode_limit = p.episode_limit();
  s.unit_dim = p.unit_dim();
  s.step_info_keys.assign(p.step_info_keys().begin(), p.step_info_keys().end());
  s.win_key = p.win_key();
  s.obs_feature_names.assign(p.obs_feature_names().begin(), p.obs_feature_names().end());
  s.state_feature_names.assign(p.state_feature_names().begin(), p.state_feature_names().end());
  s.action_names.assign(p.action_names().begin(), p.action_names().end());
  return s;
}

void ToProto(const Frame& frame, v1::Frame* out) {
  out->set_episode_step(frame.episode_step);
  out->set_map_width(frame.map_width);
  out->set_map_height(frame.map_height);
  for (const UnitFrame& u : frame.units) {
    v1::UnitFrame* p = out->add_units();
    p->set_team(u.team);
    p->set_unit_type(u.unit_type);
    p->set_x(u.x);
    p->set_y(u.y);
    p->set_health(u.health);
    p->set_health_max(u.health_max);
    p->set_shield(u.shield);
    p->set_shield_max(u.shield_max);
    p->set_alive(u.alive);
    p->set_target(u.target);
  }
}

void ToProto(const EnvironmentBatchData& batch, v1::TensorEncoding encoding,
             v1::EnvironmentBatch* out) {
  const int64_t b = static_cast<int64_t>(batch.env_ids.size());
  const EnvironmentSpec& s = batch.spec;
  out->mutable_env_ids()->Assign(batch.env_ids.begin(), batch.env_ids.end());
  EncodeTensor(absl::MakeConstSpan(batch.observations), {b, s.n_agents, s.obs_size}, encoding,
               out->mutable_observations());
  EncodeTensor(absl::MakeConstSpan(batch.state), {b, s.state_size}, encoding, out->mutable_state());
  EncodeTensor(absl::MakeConstSpan(batch.avail_actions), {b, s.n_agents, s.n_actions}, encoding,
               out->mutable_avail_actions());
  for (const StepResult& r : batch.results) {
    out->add_rewards(r.reward);
    out->add_terminated(r.terminated);
    out->add_truncated(r.truncated);
    v1::StepInfo* info = out->add_infos();
    // Every key of the family (0 after a reset, which reports none), and SMAC's three in their
    // own fields as well, where the family has them.
    for (const std::string& key : s.step_info_keys) {
      (*info->mutable_values())[key] = r.info.Value(s, key);
    }
    info->set_battle_won(r.info.Value(s, "battle_won") != 0);
    info->set_dead_allies(static_cast<int32_t>(r.info.Value(s, "dead_allies")));
    info->set_dead_enemies(static_cast<int32_t>(r.info.Value(s, "dead_enemies")));
    info->set_episode_limit(r.info.episode_limit);
    info->set_episode_step(r.info.episode_step);
  }
}

void ToProto(const EnvironmentCounters& c, v1::EnvironmentStats* out) {
  out->set_episodes(c.episodes);
  out->set_wins(c.wins);
  out->set_steps(c.steps);
  out->set_mean_return(c.episodes > 0 ? c.return_sum / c.episodes : 0.0);
  out->set_win_rate(c.episodes > 0 ? static_cast<double>(c.wins) / c.episodes : 0.0);
}

}  // namespace cadp
