// server/proto_json.h: the JSON written directly equals protobuf's MessageToJsonString (with the
// proto's field names and every primitive field) for the live view's update, value for value,
// and is written without the detour through binary (fast for a large trajectory tail).
#include "server/proto_json.h"

#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include <google/protobuf/util/json_util.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "adit/v1/map_service.pb.h"

namespace adit::server {
namespace {

std::string ProtobufJson(const google::protobuf::Message& message) {
  std::string json;
  google::protobuf::util::JsonPrintOptions print;
  print.preserve_proto_field_names = true;
  print.always_print_primitive_fields = true;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(message, &json, print).ok());
  return json;
}

std::string Direct(const google::protobuf::Message& message) {
  std::string json;
  AppendProtoJson(message, &json);
  return json;
}

adit::v1::WatchMapUpdate SampleUpdate(int tail) {
  adit::v1::WatchMapUpdate u;
  u.set_version(uint64_t{1} << 62);
  u.set_component("alpha \"the first\" \\ \n é ✓");
  u.set_resolution_m(0.05);
  u.set_tile_size_cells(256);
  u.set_full(true);
  for (int t = 0; t < 3; ++t) {
    adit::v1::MapTile* tile = u.add_tiles();
    tile->set_tile_x(-t);
    tile->set_tile_y(t);
    tile->set_version(7 + t);
    tile->set_cells_zlib(std::string(size_t(10 + t), char(0xF0 + t)));
  }
  u.add_tiles();  // all defaults: an empty bytes field
  adit::v1::RobotStatus* robot = u.add_robots();
  robot->set_robot("alpha");
  robot->set_robot_id(3);
  robot->set_submaps_in_graph(-5);
  robot->set_last_ack_age_s(std::numeric_limits<double>::quiet_NaN());
  robot->set_pose_time_s(std::numeric_limits<double>::infinity());
  robot->mutable_pose()->set_x_m(1e-300);
  robot->mutable_pose()->set_theta_rad(-3.141592653589793);
  for (int i = 0; i < tail; ++i) {
    adit::v1::TimedPose2* p = robot->add_trajectory_tail();
    p->set_time_s(1000.1 + i * 0.1);
    p->mutable_pose()->set_x_m(12.345678901234567 + i * 1e-3);
    p->mutable_pose()->set_y_m(-3.25 * i);
    p->mutable_pose()->set_theta_rad(0.1 * i);
  }
  u.add_robots()->set_robot("beta");  // no pose: the message is left out
  adit::v1::LoopClosure* c = u.add_loop_closures();
  c->set_id(-42);
  c->set_from_robot("alpha");
  c->set_to_index(9);
  c->set_type(adit::v1::ConstraintType(2));
  c->set_status(adit::v1::ConstraintStatus(1));
  c->mutable_from_pose()->set_y_m(2.5);
  u.add_components("alpha");
  u.add_components("beta");
  u.set_seconds_since_optimized(0.125);
  return u;
}

TEST(ProtoJsonTest, EqualsProtobufsJsonValueForValue) {
  const adit::v1::WatchMapUpdate update = SampleUpdate(5);
  const nlohmann::json direct = nlohmann::json::parse(Direct(update));
  const nlohmann::json protobuf = nlohmann::json::parse(ProtobufJson(update));
  EXPECT_EQ(direct, protobuf) << direct.dump(1) << "\n" << protobuf.dump(1);
  // The points where formats differ most often.
  EXPECT_EQ(direct["version"], "4611686018427387904");
  EXPECT_EQ(direct["robots"][0]["last_ack_age_s"], "NaN");
  EXPECT_EQ(direct["tiles"][3]["cells_zlib"], "");
  EXPECT_FALSE(direct["robots"][1].contains("pose"));
  EXPECT_EQ(direct["robots"][1]["trajectory_tail"], nlohmann::json::array());
  // An empty message: every primitive field printed.
  EXPECT_EQ(nlohmann::json::parse(Direct(adit::v1::WatchMapUpdate())),
            nlohmann::json::parse(ProtobufJson(adit::v1::WatchMapUpdate())));
}

TEST(ProtoJsonTest, NumbersRoundTrip) {
  const adit::v1::WatchMapUpdate update = SampleUpdate(200);
  const nlohmann::json direct = nlohmann::json::parse(Direct(update));
  const auto& tail = direct["robots"][0]["trajectory_tail"];
  ASSERT_EQ(tail.size(), 200u);
  for (int i = 0; i < 200; ++i) {
    EXPECT_EQ(tail[size_t(i)]["pose"]["x_m"].get<double>(),
              update.robots(0).trajectory_tail(i).pose().x_m());
    EXPECT_EQ(tail[size_t(i)]["time_s"].get<double>(), update.robots(0).trajectory_tail(i).time_s());
  }
}

// 100 000 poses (the largest tail /api/watch allows): protobuf's printer takes seconds (5.3 s on
// the 2-core test machine); the direct one well under one.
TEST(ProtoJsonTest, ALargeTailIsWrittenQuickly) {
  const adit::v1::WatchMapUpdate update = SampleUpdate(100000);
  const auto t0 = std::chrono::steady_clock::now();
  const std::string json = Direct(update);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GT(json.size(), size_t{5} << 20);
  EXPECT_LT(seconds, 1.0);
}

}  // namespace
}  // namespace adit::server
