#include "server/host_stream.h"

#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "protos/tensor_codec.h"

namespace cadp {
namespace {

using ::testing::HasSubstr;

EnvironmentSpec TwoByThree() {
  EnvironmentSpec s;
  s.n_agents = 2;
  s.n_actions = 3;
  s.obs_size = 1;
  s.state_size = 2;
  return s;
}

v1::HostReply Reply(uint64_t id, int slot) {
  v1::HostReply r;
  r.set_command_id(id);
  r.set_slot(slot);
  const std::vector<float> obs = {1, 2}, state = {3, 4};
  const std::vector<uint8_t> avail = {1, 0, 1, 1, 1, 0};
  EncodeTensor(absl::MakeConstSpan(obs), {2, 1}, v1::TENSOR_ENCODING_BYTES,
               r.mutable_observations());
  EncodeTensor(absl::MakeConstSpan(state), {2}, v1::TENSOR_ENCODING_BYTES, r.mutable_state());
  EncodeTensor(absl::MakeConstSpan(avail), {2, 3}, v1::TENSOR_ENCODING_BYTES,
               r.mutable_avail_actions());
  r.set_reward(1.5f);
  r.set_terminated(true);
  r.add_info_values(1);
  return r;
}

// The host's side, played by a thread: answers each command with `answer(command)`.
void Answer(HostChannel& channel, const EnvironmentSpec& spec, int count,
            std::function<v1::HostReply(const v1::HostCommand&)> answer) {
  for (int i = 0; i < count; ++i) {
    v1::HostEnvironmentsResponse out;
    if (!channel.NextOutgoing(&out)) return;
    if (!out.has_command()) continue;
    ASSERT_TRUE(channel.Deliver(answer(out.command()), spec).ok());
  }
}

TEST(HostChannelTest, RoutesRepliesAndSendsTheAcknowledgementFirst) {
  HostChannel channel;
  const EnvironmentSpec spec = TwoByThree();
  channel.SetSlots(2);
  HostCommand command;
  command.id = 7;
  command.slot = 1;
  command.kind = HostCommand::Kind::kStep;
  command.actions = {0, 2};
  HostReply reply;
  std::thread caller([&] { EXPECT_TRUE(channel.Call(command, absl::Seconds(10), &reply).ok()); });
  v1::HostEnvironmentsResponse ack;
  ack.mutable_registered()->set_scenario("remote/t");
  channel.Open(2, ack);  // a command queued before Open goes out after the acknowledgement
  v1::HostEnvironmentsResponse first, second;
  ASSERT_TRUE(channel.NextOutgoing(&first));
  EXPECT_EQ(first.registered().scenario(), "remote/t");
  ASSERT_TRUE(channel.NextOutgoing(&second));
  ASSERT_TRUE(second.has_command());
  EXPECT_EQ(second.command().kind(), v1::HOST_COMMAND_KIND_STEP);
  EXPECT_EQ(second.command().slot(), 1);
  EXPECT_FALSE(second.command().has_seed());
  EXPECT_THAT(second.command().actions(), ::testing::ElementsAre(0, 2));
  EXPECT_EQ(channel.Deliver(Reply(7, 5), spec).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(channel.Deliver(Reply(6, 1), spec).ok());  // late: dropped, the call still waits
  EXPECT_TRUE(channel.Deliver(Reply(7, 1), spec).ok());
  caller.join();
  EXPECT_EQ(reply.command_id, 7u);
  EXPECT_EQ(reply.observations, (std::vector<float>{1, 2}));
  EXPECT_EQ(reply.avail_actions, (std::vector<uint8_t>{1, 0, 1, 1, 1, 0}));
  EXPECT_EQ(reply.reward, 1.5f);
  EXPECT_TRUE(reply.terminated);
  EXPECT_EQ(reply.info_values, (std::vector<double>{1}));
}

TEST(HostChannelTest, BadTensorsDeadlinesAndClosing) {
  HostChannel channel;
  const EnvironmentSpec spec = TwoByThree();
  channel.Open(1, v1::HostEnvironmentsResponse());
  v1::HostEnvironmentsResponse ack;
  ASSERT_TRUE(channel.NextOutgoing(&ack));
  HostCommand command;
  command.id = 1;
  HostReply reply;

  std::thread host([&] {
    Answer(channel, spec, 1, [](const v1::HostCommand& c) {
      v1::HostReply r = Reply(c.command_id(), c.slot());
      r.mutable_state()->mutable_shape()->Set(0, 3);  // [3], with two values
      return r;
    });
  });
  absl::Status st = channel.Call(command, absl::Seconds(10), &reply);
  host.join();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("state"));

  command.id = 2;
  st = channel.Call(command, absl::Milliseconds(50), &reply);  // nobody answers
  EXPECT_EQ(st.code(), absl::StatusCode::kDeadlineExceeded);

  command.id = 3;
  std::thread closer([&] {
    absl::SleepFor(absl::Milliseconds(50));
    channel.Close("the host's stream ended");
  });
  st = channel.Call(command, absl::Seconds(10), &reply);  // woken by Close, not the deadline
  closer.join();
  EXPECT_EQ(st.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(st.message(), HasSubstr("the host's stream ended"));
  v1::HostEnvironmentsResponse none;
  EXPECT_FALSE(channel.NextOutgoing(&none));
  EXPECT_EQ(channel.Call(command, absl::Seconds(1), &reply).code(), absl::StatusCode::kUnavailable);
}

}  // namespace
}  // namespace cadp
