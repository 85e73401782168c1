// Policy files and the exported policy's forward without the server.
#include "clients/cpp/npz.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "clients/cpp/decentralized_policy.h"
#include "clients/cpp/policy_file.h"
#include "core/agents/agent_network.h"
#include "core/util/rng.h"
#include "gtest/gtest.h"

namespace cadp {
namespace {

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          (name + "_" + std::to_string(::getpid()) + ".npz"))
      .string();
}

TEST(Npz, RoundTripsFloatAndByteArrays) {
  const std::string path = TempPath("npz_roundtrip");
  std::vector<NpyArray> arrays = {NpyArray::Float("fc1.weight", {2, 3}, {1, 2, 3, 4, 5, 6}),
                                  NpyArray::Float("fc1.bias", {2}, {-1.5f, 0.25f}),
                                  NpyArray::Bytes("__layout__", {'{', '}'})};
  ASSERT_TRUE(WriteNpz(path, arrays).ok());
  auto back = ReadNpz(path);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->size(), 3u);
  EXPECT_EQ((*back)[0].name, "fc1.weight");
  EXPECT_EQ((*back)[0].shape, (std::vector<int64_t>{2, 3}));
  EXPECT_EQ((*back)[0].floats, arrays[0].floats);
  EXPECT_EQ((*back)[1].shape, (std::vector<int64_t>{2}));
  EXPECT_EQ((*back)[1].floats, arrays[1].floats);
  EXPECT_EQ((*back)[2].type, NpyArray::Type::kUint8);
  EXPECT_EQ((*back)[2].bytes, arrays[2].bytes);
  std::remove(path.c_str());
}

TEST(Npz, HeaderIsPaddedToSixtyFourBytes) {
  const std::string npy = EncodeNpy(NpyArray::Float("x", {3}, {1, 2, 3}));
  EXPECT_EQ((npy.size() - 12) % 64, 0u);  // 12 = payload bytes
  EXPECT_NE(npy.find("'shape': (3,)"), std::string::npos);
  EXPECT_EQ(npy[npy.size() - 13], '\n');
}

TEST(Npz, MissingAndBrokenFilesAreErrors) {
  EXPECT_EQ(ReadNpz("/nonexistent/x.npz").status().code(), absl::StatusCode::kNotFound);
  const std::string path = TempPath("npz_broken");
  FILE* f = std::fopen(path.c_str(), "wb");
  std::fputs("not a zip at all, just some text that is long enough", f);
  std::fclose(f);
  EXPECT_EQ(ReadNpz(path).status().code(), absl::StatusCode::kInvalidArgument);
  std::remove(path.c_str());
}

// Every truncation is an error and no single corrupted byte crashes the reader (run under the
// sanitizers too): forged sizes and offsets are bounded by the file.
TEST(Npz, TruncatedAndCorruptedFilesNeverCrash) {
  const std::string path = TempPath("npz_fuzz"), bad = TempPath("npz_fuzz_bad");
  ASSERT_TRUE(WriteNpz(path, {NpyArray::Float("w", {2, 2}, {1, 2, 3, 4}),
                              NpyArray::Bytes("__layout__", {'{', '}'})})
                  .ok());
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  auto write = [&](const std::string& content) {
    std::ofstream out(bad, std::ios::binary | std::ios::trunc);
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
  };
  for (size_t cut = 0; cut < bytes.size(); ++cut) {
    write(bytes.substr(0, cut));
    EXPECT_FALSE(ReadNpz(bad).ok()) << "cut at " << cut;
  }
  for (size_t at = 0; at < bytes.size(); ++at) {
    for (unsigned char value : {0x00, 0xFF, 0x7F}) {
      std::string corrupted = bytes;
      corrupted[at] = static_cast<char>(value);
      write(corrupted);
      ReadNpz(bad).IgnoreError();  // ok or an error, never a crash
    }
  }
  std::remove(path.c_str());
  std::remove(bad.c_str());
}

class DecentralizedPolicyTest : public ::testing::TestWithParam<AgentConfig> {};

// Export a network's decentralized tensors to a file, load them with no server, and compare the
// forward with core's Policy over a few steps of recurrence.
TEST_P(DecentralizedPolicyTest, FileForwardEqualsCorePolicy) {
  const AgentConfig config = GetParam();
  const int n = 3, a = 5, o = 7, envs = 2;
  Rng rng(7);
  AgentNetwork<float> network(config, n, a, o, &rng);
  std::shared_ptr<const Policy> core = Policy::FromNetwork(network);
  ExportedPolicy exported;
  for (const NamedTensor& t : core->ExportDecentralized()) {
    exported.tensors.push_back({t.name, t.shape, t.data});
  }
  v1::PolicyInputLayout& l = exported.layout;
  l.set_n_agents(n);
  l.set_n_actions(a);
  l.set_obs_size(o);
  l.set_input_last_action(config.input_last_action);
  l.set_input_agent_id(config.input_agent_id);
  l.set_input_size(core->input_size());
  l.set_agent_kind(config.kind == AgentKind::kCadp ? "cadp" : "rnn");
  l.set_advice_path(config.advice_path == AdvicePath::kRecurrent ? "recurrent" : "head");
  l.set_hidden_dim(config.hidden_dim);
  l.set_attention_heads(config.attention_heads);
  l.set_attention_embed_dim(config.attention_embed_dim);
  exported.t_env = 1234;
  const std::string path = TempPath("policy_forward");
  ASSERT_TRUE(WritePolicyFile(path, exported).ok());
  auto loaded = DecentralizedPolicy::Load(path);
  std::remove(path.c_str());
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->t_env(), 1234);
  EXPECT_EQ(loaded->layout().agent_kind(), l.agent_kind());

  const int h = config.hidden_dim;
  std::vector<float> hidden(envs * n * h, 0.0f), q(envs * n * a);
  std::vector<int32_t> last(envs * n, -1);
  loaded->Reset(envs);
  for (int t = 0; t < 4; ++t) {
    std::vector<float> obs(envs * n * o);
    for (float& x : obs) x = static_cast<float>(rng.Uniform() * 2 - 1);
    ASSERT_TRUE(core->Step(ExecutionMode::kDecentralized, obs, last, hidden, absl::MakeSpan(hidden),
                           absl::MakeSpan(q), {})
                    .ok());
    std::vector<float> q_file;
    auto actions = loaded->Act(obs, {}, &q_file);
    ASSERT_TRUE(actions.ok()) << actions.status();
    ASSERT_EQ(q_file.size(), q.size());
    for (size_t k = 0; k < q.size(); ++k) EXPECT_FLOAT_EQ(q_file[k], q[k]) << "t=" << t;
    for (int r = 0; r < envs * n; ++r) {
      int best = 0;
      for (int j = 1; j < a; ++j) best = q[r * a + j] > q[r * a + best] ? j : best;
      EXPECT_EQ((*actions)[r], best);
      last[r] = best;
    }
  }
}

AgentConfig Config(AgentKind kind, AdvicePath path) {
  AgentConfig c;
  c.kind = kind;
  c.advice_path = path;
  c.hidden_dim = 8;
  c.attention_heads = 2;
  c.attention_embed_dim = 4;
  return c;
}

INSTANTIATE_TEST_SUITE_P(Kinds, DecentralizedPolicyTest,
                         ::testing::Values(Config(AgentKind::kCadp, AdvicePath::kHead),
                                           Config(AgentKind::kCadp, AdvicePath::kRecurrent),
                                           Config(AgentKind::kRnn, AdvicePath::kHead)));

TEST(PolicyFile, FileWithoutLayoutIsRejected) {
  const std::string path = TempPath("policy_nolayout");
  ASSERT_TRUE(WriteNpz(path, {NpyArray::Float("fc1.weight", {1, 1}, {1})}).ok());
  auto r = ReadPolicyFile(path);
  std::remove(path.c_str());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("__layout__"), std::string::npos);
}

}  // namespace
}  // namespace cadp
