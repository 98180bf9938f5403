// facerelayd --nats end to end with real processes on loopback: Debian's nats-server
// started by the test (tests/nats_server.h), facerelayd on ephemeral ports, the bundled
// take (a slice of alex_rom_3 through the face kit, as replay_test.cpp makes it) replayed
// by facerelay-replay over TCP, and subscribers of the same rig over TCP and over NATS.
// Every frame received over NATS is the TCP frame of the same sequence, byte for byte;
// facerelay-sub --nats applies drive frames to the rig file it fetched over NATS into the
// TCP float32 frames; control over NATS lists the same rigs. A daemon whose NATS server
// cannot be reached does not start. Skipped when nats-server is not installed.
//
// Every child is killed in teardown; every wait is bounded; nothing asserts on time.

#include <nats/nats.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <regex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "clients/lib/client.h"
#include "clients/lib/nats_client.h"
#include "core/c3d.h"
#include "core/live_link_csv.h"
#include "core/take.h"
#include "proto/state.pb.h"
#include "tests/integration/child_process.h"
#include "tests/nats_server.h"
#include "tests/test_data.h"
#include "tests/test_files.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using test::Child;
using test::daemon_command;
using test::eventually;
using test::run_tool;
using test::slurp;

constexpr std::size_t kSliceFirst = 600;
constexpr std::size_t kSliceFrames = 46;
constexpr double kTakeRate = 120.0;
constexpr std::uint32_t kSourceId = 31;

/// The frames one receiver got, by sequence, as their messages' bytes.
using Frames = std::map<std::uint64_t, std::string>;

/// Receives frames into `frames` until `count` came or none came for 10 s.
template <class Receiver>
void receive_frames(Receiver& receiver, std::size_t count, Frames& frames) {
  client::ReceivedFrame frame;
  while (frames.size() < count && receiver.receive_frame(frame, 10s)) {
    frames[frame.message.sequence()] = frame.message.SerializeAsString();
  }
}

class NatsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!test::NatsServer::is_installed() || !take_.empty()) return;  // made once
    dir_ = test::scratch_dir("facerelay_nats_test");
    const fs::path kit = test::ict_kit();
    const fs::path layout = kit / "markers/ict39.json";
    rig_file_ = dir_ / "target_a.rig";
    if (run_tool({FACERELAY_RIG_EXE, "build", "--mesh", (kit / "identities/target_a.obj").string(),
                  "--layout", layout.string(), "--out", rig_file_.string()},
                 dir_, "build_target_a", 120s) != 0) {
      setup_error_ = "facerelay-rig build failed";
      return;
    }
    Take live_link = read_live_link_csv(test::data_path("takes/arkit/alex_rom_3.csv"));
    Take slice;
    slice.rate_hz = live_link.rate_hz;
    slice.channel_names = live_link.channel_names;
    const std::size_t C = live_link.channel_count();
    for (std::size_t f = kSliceFirst; f < kSliceFirst + kSliceFrames; ++f) {
      slice.timestamps_s.push_back(live_link.timestamps_s[f] - live_link.timestamps_s[kSliceFirst]);
      slice.timecodes.push_back(live_link.timecodes[f]);
      slice.frame_valid.push_back(live_link.frame_valid[f]);
      slice.channels.insert(slice.channels.end(), live_link.channels.begin() + f * C,
                            live_link.channels.begin() + (f + 1) * C);
    }
    const fs::path slice_csv = dir_ / "slice.csv";
    write_live_link_csv(slice_csv, slice);
    take_ = dir_ / "take.c3d";
    if (run_tool({FACERELAY_KIT_EXE, "synth", "--kit", kit.string(), "--layout", layout.string(),
                  "--actor", (kit / "identities/actor.obj").string(), "--take", slice_csv.string(),
                  "--rate", std::to_string(kTakeRate), "--out", take_.string()},
                 dir_, "synth") != 0) {
      setup_error_ = "facerelay-kit synth failed";
      return;
    }
    frame_count_ = read_c3d(take_).frame_count();
  }

  void SetUp() override {
    if (!test::NatsServer::is_installed()) GTEST_SKIP() << test::NatsServer::missing_reason();
    ASSERT_TRUE(setup_error_.empty()) << setup_error_;
    ASSERT_GT(frame_count_, 100u);
    nats_ = std::make_unique<test::NatsServer>(
        dir_ / ::testing::UnitTest::GetInstance()->current_test_info()->name());
    ASSERT_FALSE(nats_->url().empty()) << nats_->error();
    start_daemon({"--nats", nats_->url()});
  }

  void TearDown() override {
    control_.reset();
    test::stop_daemon_cleanly(daemon_);
    children_.clear();
    nats_.reset();
  }

  void start_daemon(const std::vector<std::string>& extra) {
    const std::vector<std::string> argv = daemon_command(FACERELAYD_EXE, dir_, "warning", extra);
    daemon_ = std::make_unique<Child>(argv, dir_ / "daemon.out", dir_ / "daemon.err");
    const auto m = daemon_->await_output(
        std::regex(R"(facerelayd listening udp=(\d+) tcp=(\d+) metrics=(\d+))"), 10s);
    ASSERT_TRUE(m) << "facerelayd printed no listening line\n" << daemon_->describe();
    tcp_port_ = static_cast<std::uint16_t>(std::stoi((*m)[2]));
    control_ = std::make_unique<client::Client>(connect_options("test-control"));
  }

  client::ConnectOptions connect_options(const std::string& name) const {
    client::ConnectOptions o;
    o.port = tcp_port_;
    o.client_name = name;
    o.timeout = 10s;
    return o;
  }
  std::string tcp_address() const { return "127.0.0.1:" + std::to_string(tcp_port_); }

  /// facerelay-replay of the take over TCP: registers target_a (reused when it exists),
  /// binds it to kSourceId and calibrates on the first frame.
  Child& replay(const std::string& name) {
    return test::spawn_child(
        children_, dir_,
        {FACERELAY_REPLAY_EXE, "--take", take_.string(), "--tcp", tcp_address(), "--control",
         tcp_address(), "--source-id", std::to_string(kSourceId), "--calibrate-frame", "0",
         "--bind", "--register", "target_a=" + rig_file_.string(), "--speed", "0.5"},
        name);
  }

  static fs::path dir_;
  static fs::path rig_file_;
  static fs::path take_;
  static std::size_t frame_count_;
  static std::string setup_error_;

  std::unique_ptr<test::NatsServer> nats_;
  std::unique_ptr<Child> daemon_;
  std::vector<std::unique_ptr<Child>> children_;
  std::unique_ptr<client::Client> control_;
  std::uint16_t tcp_port_ = 0;
};

fs::path NatsTest::dir_;
fs::path NatsTest::rig_file_;
fs::path NatsTest::take_;
std::size_t NatsTest::frame_count_ = 0;
std::string NatsTest::setup_error_;

TEST_F(NatsTest, EveryFrameOverNatsIsTheTcpFrameOfItsSequenceByteForByte) {
  const std::uint32_t rig_id = control_->register_rig("target_a", rig_file_).rig_id();
  const v1::RigInfo rig = *control_->find_rig("target_a");
  const std::vector<std::uint32_t> ids = {rig_id};
  client::Client tcp_float32(connect_options("tcp-float32"));
  tcp_float32.subscribe(ids, v1::VERTEX_ENCODING_FLOAT32);
  client::Client tcp_drive(connect_options("tcp-drive"));
  tcp_drive.subscribe(ids, v1::VERTEX_ENCODING_DRIVE);
  client::NatsClient nats_float32({.url = nats_->url(), .client_name = "nats-float32"});
  nats_float32.subscribe(rig, v1::VERTEX_ENCODING_FLOAT32);
  client::NatsClient nats_drive({.url = nats_->url(), .client_name = "nats-drive"});
  nats_drive.subscribe(rig, v1::VERTEX_ENCODING_DRIVE);

  std::map<std::string, Frames> received;
  std::vector<std::thread> receivers;
  receivers.emplace_back(
      [&, f = &received["tcp float32"]] { receive_frames(tcp_float32, frame_count_, *f); });
  receivers.emplace_back(
      [&, f = &received["tcp drive"]] { receive_frames(tcp_drive, frame_count_, *f); });
  receivers.emplace_back(
      [&, f = &received["nats float32"]] { receive_frames(nats_float32, frame_count_, *f); });
  receivers.emplace_back(
      [&, f = &received["nats drive"]] { receive_frames(nats_drive, frame_count_, *f); });
  Child& replayed = replay("replay_bytes");
  EXPECT_EQ(replayed.wait_for(60s), std::optional<int>(0)) << replayed.describe();
  for (std::thread& t : receivers) t.join();

  for (const std::string encoding : {"float32", "drive"}) {
    const Frames& tcp = received.at("tcp " + encoding);
    const Frames& nats = received.at("nats " + encoding);
    EXPECT_EQ(tcp.size(), frame_count_) << encoding;
    EXPECT_EQ(nats.size(), tcp.size()) << encoding;
    std::size_t differing = 0;
    for (const auto& [sequence, bytes] : tcp) {
      const auto it = nats.find(sequence);
      ASSERT_NE(it, nats.end()) << encoding << " sequence " << sequence << " not over NATS";
      if (it->second != bytes) ++differing;
    }
    EXPECT_EQ(differing, 0u) << encoding << " frames over NATS differ from TCP's";
    std::cout << encoding << ": " << nats.size() << " frames over NATS, each the TCP frame ("
              << tcp.begin()->second.size() << " bytes of VertexFrame)\n";
  }
  EXPECT_EQ(nats_float32.frames_dropped() + nats_drive.frames_dropped(), 0u);

  // Control over NATS: the same rigs as over TCP, and the same rig file.
  const std::vector<v1::RigInfo> over_tcp = control_->list_rigs();
  const std::vector<v1::RigInfo> over_nats = nats_float32.list_rigs();
  ASSERT_EQ(over_nats.size(), over_tcp.size());
  for (std::size_t i = 0; i < over_tcp.size(); ++i)
    EXPECT_EQ(over_nats[i].SerializeAsString(), over_tcp[i].SerializeAsString()) << i;
  EXPECT_TRUE(nats_drive.get_rig_file(rig_id) == test::read_bytes(rig_file_));
}

TEST_F(NatsTest, FacerelaySubOverNatsAppliesDriveFramesIntoTheTcpFloat32Frames) {
  control_->register_rig("target_a", rig_file_);
  const auto sub = [&](std::vector<std::string> transport, const std::string& encoding,
                       const std::string& name) -> Child& {
    std::vector<std::string> argv = {FACERELAY_SUB_EXE};
    argv.insert(argv.end(), transport.begin(), transport.end());
    argv.insert(argv.end(), {"--rig", "target_a", "--encoding", encoding, "--frames",
                             std::to_string(frame_count_), "--idle-timeout", "15", "--frvc",
                             (dir_ / (name + ".frvc")).string(), "--json",
                             (dir_ / (name + ".json")).string(), "--quiet"});
    Child& child = test::spawn_child(children_, dir_, argv, name);
    EXPECT_TRUE(child.await_output(std::regex("subscribed to"), 30s)) << child.describe();
    return child;
  };
  Child& over_tcp = sub({"--connect", tcp_address()}, "float32", "sub_tcp_float32");
  Child& over_nats = sub({"--nats", nats_->url()}, "drive", "sub_nats_drive");
  Child& replayed = replay("replay_sub");
  EXPECT_EQ(replayed.wait_for(60s), std::optional<int>(0)) << replayed.describe();
  ASSERT_EQ(over_tcp.wait_for(30s), std::optional<int>(0)) << over_tcp.describe();
  ASSERT_EQ(over_nats.wait_for(30s), std::optional<int>(0)) << over_nats.describe();
  const nlohmann::json j = nlohmann::json::parse(slurp(dir_ / "sub_nats_drive.json"));
  EXPECT_EQ(j.at("transport"), "nats");
  EXPECT_EQ(j.at("nats_dropped").get<std::size_t>(), 0u);
  EXPECT_EQ(j.at("rigs")[0].at("frames").get<std::size_t>(), frame_count_);
  EXPECT_EQ(j.at("rigs")[0].at("gaps").get<std::size_t>(), 0u);
  const std::string tcp_frvc = test::read_bytes(dir_ / "sub_tcp_float32.frvc");
  const std::string nats_frvc = test::read_bytes(dir_ / "sub_nats_drive.frvc");
  EXPECT_EQ(tcp_frvc.size(), 24 + 12 * std::size_t{26719} * frame_count_);
  // The header's rate is each subscriber's measured one: compare the frames.
  ASSERT_EQ(nats_frvc.size(), tcp_frvc.size());
  EXPECT_TRUE(nats_frvc.compare(24, std::string::npos, tcp_frvc, 24) == 0)
      << "drive frames applied from the rig file fetched over NATS differ from TCP's float32";
  std::cout << "facerelay-sub --nats drive: " << j.at("rigs")[0].dump() << "\n";
}

// ---------------------------------------------------------------------------------------
// Several nodes (README "Several nodes"): nats-server with JetStream, two facerelayd
// nodes, rigs registered on one and spread over both, the take replayed through one.

constexpr int kLeaseMs = 1500;
constexpr std::size_t kClusterRigs = 4;

/// A key-value bucket of the cluster read with plain libnats (as an operator's `nats kv
/// get` would).
class KvReader {
 public:
  KvReader(const std::string& url, const std::string& bucket) {
    EXPECT_EQ(natsConnection_ConnectTo(&connection_, url.c_str()), NATS_OK);
    EXPECT_EQ(natsConnection_JetStream(&js_, connection_, nullptr), NATS_OK);
    EXPECT_EQ(js_KeyValue(&kv_, js_, bucket.c_str()), NATS_OK) << bucket;
  }
  ~KvReader() {
    if (kv_) kvStore_Destroy(kv_);
    if (js_) jsCtx_Destroy(js_);
    if (connection_) natsConnection_Destroy(connection_);
  }
  /// The key's value, empty when it has none.
  std::string value(const std::string& key) {
    kvEntry* entry = nullptr;
    if (kv_ == nullptr || kvStore_Get(&entry, kv_, key.c_str()) != NATS_OK) return {};
    std::string value(static_cast<const char*>(kvEntry_Value(entry)),
                      static_cast<std::size_t>(kvEntry_ValueLen(entry)));
    kvEntry_Destroy(entry);
    return value;
  }

 private:
  natsConnection* connection_ = nullptr;
  jsCtx* js_ = nullptr;
  kvStore* kv_ = nullptr;
};

/// The holder of rig `rig_id`'s lease (facerelay_leases): empty while none holds it.
class LeaseReader : public KvReader {
 public:
  explicit LeaseReader(const std::string& url) : KvReader(url, "facerelay_leases") {}
  std::string holder(std::uint32_t rig_id) { return value("rig." + std::to_string(rig_id)); }
};

/// Every reply to one `request` sent on `subject`, gathered for `wait`: how many nodes
/// answered it, and what.
std::vector<v1::Reply> replies_to(const std::string& url, const std::string& subject,
                                  const v1::Request& request, std::chrono::milliseconds wait) {
  natsConnection* connection = nullptr;
  natsSubscription* subscription = nullptr;
  natsInbox* inbox = nullptr;
  std::vector<v1::Reply> replies;
  if (natsConnection_ConnectTo(&connection, url.c_str()) == NATS_OK &&
      natsInbox_Create(&inbox) == NATS_OK &&
      natsConnection_SubscribeSync(&subscription, connection, inbox) == NATS_OK) {
    v1::Envelope envelope;
    *envelope.mutable_request() = request;
    const std::string bytes = envelope.SerializeAsString();
    natsConnection_PublishRequest(connection, subject.c_str(), inbox, bytes.data(),
                                  static_cast<int>(bytes.size()));
    const auto deadline = test::Clock::now() + wait;
    for (auto now = test::Clock::now(); now < deadline; now = test::Clock::now()) {
      natsMsg* message = nullptr;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - now);
      if (natsSubscription_NextMsg(&message, subscription,
                                   std::max<std::int64_t>(left.count(), 1)) != NATS_OK)
        continue;
      v1::Envelope reply;
      if (reply.ParseFromArray(natsMsg_GetData(message), natsMsg_GetDataLength(message)) &&
          reply.has_reply())
        replies.push_back(reply.reply());
      natsMsg_Destroy(message);
    }
  }
  if (subscription) natsSubscription_Destroy(subscription);
  if (inbox) natsInbox_Destroy(inbox);
  if (connection) natsConnection_Destroy(connection);
  return replies;
}

/// A frame's bytes without what differs between rigs and nodes (the rig id, the
/// publish time): what a single daemon computes for that sequence.
std::string computed_part(v1::VertexFrame frame) {
  frame.set_rig_id(0);
  frame.set_publish_time_ns(0);
  return frame.SerializeAsString();
}

class NatsClusterTest : public NatsTest {
 protected:
  void SetUp() override {
    if (!test::NatsServer::is_installed()) GTEST_SKIP() << test::NatsServer::missing_reason();
    ASSERT_TRUE(setup_error_.empty()) << setup_error_;
    nats_ = std::make_unique<test::NatsServer>(
        dir_ / ::testing::UnitTest::GetInstance()->current_test_info()->name(), "", 0, true);
    ASSERT_FALSE(nats_->url().empty()) << nats_->error();
    a_ = start_node("a", a_port_);
    b_ = start_node("b", b_port_);
    ASSERT_TRUE(a_ && b_);
    tcp_port_ = a_port_;
    control_ = std::make_unique<client::Client>(connect_options("test-control"));
    // Registered on node a, bound to the take's source there.
    for (std::size_t i = 0; i < kClusterRigs; ++i) {
      const std::string name = "cluster_rig_" + std::to_string(i);
      ids_.push_back(control_->register_rig(name, rig_file_).rig_id());
      names_[ids_.back()] = name;
    }
    control_->bind_source(kSourceId, ids_);
    nats_control_ = std::make_unique<client::NatsClient>(
        client::NatsConnectOptions{.url = nats_->url(), .client_name = "cluster-control"});
    // Spread: each rig owned by one node, two each.
    ASSERT_TRUE(eventually(
        [&] {
          owners_.clear();
          for (const v1::RigInfo& rig : nats_control_->list_rigs())
            if (!rig.owner_node().empty()) owners_[rig.rig_id()] = rig.owner_node();
          return owners_.size() == kClusterRigs &&
                 std::count_if(owners_.begin(), owners_.end(),
                               [](const auto& o) { return o.second == "a"; }) == 2;
        },
        20s))
        << "the rigs did not spread over both nodes\n"
        << a_->describe() << b_->describe();
  }

  void TearDown() override {
    nats_control_.reset();
    control_.reset();
    test::stop_daemon_cleanly(a_);
    test::stop_daemon_cleanly(b_);
    children_.clear();
    nats_.reset();
  }

  std::unique_ptr<Child> start_node(const std::string& node, std::uint16_t& port) {
    const std::vector<std::string> argv = daemon_command(
        FACERELAYD_EXE, dir_, "info",
        // Only the float32 frames the test compares, and 64 MiB (50 frames of
        // its 4 rigs) of NATS queue, so that on a machine loaded by other tests
        // no node drops (nats_backlog) a frame the test counts.
        {"--nats", nats_->url(), "--nats-node", node, "--nats-lease-ms", std::to_string(kLeaseMs),
         "--nats-encodings", "float32", "--nats-max-pending-bytes", std::to_string(64u << 20)});
    auto child = std::make_unique<Child>(argv, dir_ / ("node_" + node + ".out"),
                                         dir_ / ("node_" + node + ".err"));
    const auto m = child->await_output(
        std::regex(R"(facerelayd listening udp=(\d+) tcp=(\d+) metrics=(\d+))"), 10s);
    EXPECT_TRUE(m) << "node " << node << " printed no listening line\n" << child->describe();
    if (!m) return nullptr;
    port = static_cast<std::uint16_t>(std::stoi((*m)[2]));
    return child;
  }

  /// The rigs node `port` lists over TCP: its own.
  std::map<std::uint32_t, v1::RigInfo> rigs_of(std::uint16_t port) {
    client::ConnectOptions o = connect_options("list");
    o.port = port;
    client::Client node(o);
    std::map<std::uint32_t, v1::RigInfo> rigs;
    for (const v1::RigInfo& rig : node.list_rigs()) rigs[rig.rig_id()] = rig;
    return rigs;
  }

  std::unique_ptr<client::NatsClient> subscriber(std::uint32_t rig_id) {
    auto sub = std::make_unique<client::NatsClient>(client::NatsConnectOptions{
        .url = nats_->url(), .client_name = "sub-" + std::to_string(rig_id)});
    v1::RigInfo rig;
    rig.set_rig_id(rig_id);
    rig.set_name(names_.at(rig_id));
    sub->subscribe(rig, v1::VERTEX_ENCODING_FLOAT32);
    return sub;
  }

  std::unique_ptr<Child> a_, b_;
  std::uint16_t a_port_ = 0, b_port_ = 0;
  std::unique_ptr<client::NatsClient> nats_control_;
  std::vector<std::uint32_t> ids_;
  std::map<std::uint32_t, std::string> names_;
  std::map<std::uint32_t, std::string> owners_;
};

TEST_F(NatsClusterTest, RigsSpreadOverTwoNodesAndAReplayThroughOneReachesEveryRigOnNats) {
  // Ids unique, each rig owned by exactly one node: its own list over TCP.
  EXPECT_EQ(std::set<std::uint32_t>(ids_.begin(), ids_.end()).size(), kClusterRigs);
  const auto on_a = rigs_of(a_port_);
  const auto on_b = rigs_of(b_port_);
  EXPECT_EQ(on_a.size() + on_b.size(), kClusterRigs);
  for (const auto& [id, owner] : owners_) {
    EXPECT_EQ(on_a.count(id), owner == "a" ? 1u : 0u) << id;
    EXPECT_EQ(on_b.count(id), owner == "b" ? 1u : 0u) << id;
    const auto& listed = owner == "a" ? on_a : on_b;
    if (listed.count(id)) {
      EXPECT_EQ(listed.at(id).name(), names_[id]);
      EXPECT_EQ(listed.at(id).source_id(), kSourceId);
    }
  }

  // facerelay.v1.control is answered once, by either node, from the cluster's view;
  // facerelay.v1.node.b.control by node b, from its own rigs.
  v1::Request list;
  list.set_request_id(1);
  list.mutable_list_rigs();
  // (Each node's view is as of its last round: asked until the answer has every owner.)
  std::vector<v1::Reply> cluster_replies;
  EXPECT_TRUE(eventually([&] {
    cluster_replies = replies_to(nats_->url(), "facerelay.v1.control", list, 500ms);
    EXPECT_EQ(cluster_replies.size(), 1u) << "facerelay.v1.control answered by more than one node";
    if (cluster_replies.size() != 1 ||
        cluster_replies[0].list_rigs().rigs_size() != static_cast<int>(kClusterRigs))
      return false;
    for (const v1::RigInfo& rig : cluster_replies[0].list_rigs().rigs())
      if (rig.owner_node() != owners_[rig.rig_id()]) return false;
    return true;
  })) << "the cluster's list_rigs does not name each rig's owner";
  const std::vector<v1::Reply> b_replies =
      replies_to(nats_->url(), "facerelay.v1.node.b.control", list, 500ms);
  ASSERT_EQ(b_replies.size(), 1u);
  std::set<std::uint32_t> b_listed;
  for (const v1::RigInfo& rig : b_replies[0].list_rigs().rigs()) b_listed.insert(rig.rig_id());
  std::set<std::uint32_t> b_owned;
  for (const auto& [id, rigs_on_b] : on_b) b_owned.insert(id);
  EXPECT_EQ(b_listed, b_owned);

  std::map<std::uint32_t, std::unique_ptr<client::NatsClient>> subs;
  for (const std::uint32_t id : ids_) subs[id] = subscriber(id);
  std::map<std::uint32_t, Frames> received;
  std::vector<std::thread> receivers;
  for (const std::uint32_t id : ids_) {
    receivers.emplace_back(
        [&, id, f = &received[id]] { receive_frames(*subs[id], frame_count_, *f); });
  }
  Child& replayed = test::spawn_child(
      children_, dir_,
      {FACERELAY_REPLAY_EXE, "--take", take_.string(), "--tcp", tcp_address(), "--source-id",
       std::to_string(kSourceId), "--calibrate-frame", "0", "--speed", "0.5"},
      "replay_cluster");
  EXPECT_EQ(replayed.wait_for(60s), std::optional<int>(0)) << replayed.describe();
  for (std::thread& t : receivers) t.join();

  // Every frame, on every rig, whichever node owns it; each the frame a rig of node a
  // (where the source comes in, as a single daemon) computed for that sequence.
  const std::uint32_t reference = std::find_if(owners_.begin(), owners_.end(), [](const auto& o) {
                                    return o.second == "a";
                                  })->first;
  for (const std::uint32_t id : ids_) {
    const Frames& frames = received[id];
    EXPECT_EQ(frames.size(), frame_count_) << "rig " << id << " on node " << owners_[id];
    std::size_t differing = 0;
    for (const auto& [sequence, bytes] : received[reference]) {
      const auto it = frames.find(sequence);
      ASSERT_NE(it, frames.end()) << "rig " << id << ": sequence " << sequence << " missing";
      v1::Envelope mine, theirs;
      ASSERT_TRUE(mine.ParseFromString(it->second) && theirs.ParseFromString(bytes));
      if (computed_part(mine.vertex_frame()) != computed_part(theirs.vertex_frame())) ++differing;
    }
    EXPECT_EQ(differing, 0u) << "rig " << id << " on node " << owners_[id];
    EXPECT_EQ(subs[id]->frames_dropped(), 0u);
  }
  std::cout << "cluster: " << kClusterRigs << " rigs on 2 nodes, " << frame_count_
            << " frames each over NATS, equal per sequence to node a's\n";

  // A node stopped cleanly releases its rigs as it goes, with their final sequence, and
  // the other takes them at its next round, continuing right after it: the sequence
  // recorded since is the last frame's, not one past the takeover gap.
  LeaseReader leases(nats_->url());
  const auto stopping = test::Clock::now();
  test::stop_daemon_cleanly(b_);
  ASSERT_TRUE(eventually(
      [&] {
        for (const auto& [id, owner] : owners_)
          if (leases.holder(id) != "a") return false;
        return true;
      },
      10s))
      << a_->describe();
  KvReader rigs(nats_->url(), "facerelay_rigs");
  for (const auto& [id, owner] : owners_) {
    if (owner != "b") continue;
    state::v1::ClusterRigSequence sequence;
    ASSERT_TRUE(sequence.ParseFromString(rigs.value("sequence." + std::to_string(id)))) << id;
    EXPECT_EQ(sequence.sequence(), received[id].rbegin()->first) << "rig " << id;
  }
  std::cout << "node b stopped (SIGINT): node a held its rigs "
            << std::chrono::duration_cast<std::chrono::milliseconds>(test::Clock::now() - stopping)
                   .count()
            << " ms after the signal\n";
}

TEST_F(NatsClusterTest, AKilledNodesRigsComeBackOnTheOtherWithTheirIdsAndFramesResumeAfterAGap) {
  std::vector<std::uint32_t> of_b;
  for (const auto& [id, owner] : owners_)
    if (owner == "b") of_b.push_back(id);
  ASSERT_EQ(of_b.size(), 2u);
  struct Arrival {
    std::uint64_t sequence;
    test::Clock::time_point at;
  };
  std::map<std::uint32_t, std::vector<Arrival>> arrivals;
  std::mutex mutex;
  std::atomic<bool> stop{false};
  std::vector<std::thread> receivers;
  std::map<std::uint32_t, std::unique_ptr<client::NatsClient>> subs;
  for (const std::uint32_t id : of_b) subs[id] = subscriber(id);
  for (const std::uint32_t id : of_b) {
    receivers.emplace_back([&, id] {
      client::ReceivedFrame frame;
      while (!stop.load()) {
        if (!subs[id]->receive_frame(frame, 100ms)) continue;
        std::lock_guard lock(mutex);
        arrivals[id].push_back({frame.message.sequence(), test::Clock::now()});
      }
    });
  }
  const auto count = [&](std::uint32_t id) {
    std::lock_guard lock(mutex);
    return arrivals[id].size();
  };
  Child& replayed = test::spawn_child(
      children_, dir_,
      {FACERELAY_REPLAY_EXE, "--take", take_.string(), "--tcp", tcp_address(), "--source-id",
       std::to_string(kSourceId), "--calibrate-frame", "0", "--loop"},
      "replay_takeover");
  // A second of frames: node b has recorded a sequence past 0 (every third of a lease).
  ASSERT_TRUE(eventually([&] { return count(of_b[0]) >= 120 && count(of_b[1]) >= 120; }, 20s))
      << replayed.describe();

  LeaseReader leases(nats_->url());
  const auto killed = test::Clock::now();
  b_->kill();  // SIGKILL: no release, its leases run out
  test::Clock::time_point expired{}, claimed{};
  ASSERT_TRUE(eventually(
      [&] {
        const std::string holder = leases.holder(of_b[0]);
        const auto now = test::Clock::now();
        if (holder != "b" && expired == test::Clock::time_point{}) expired = now;
        if (holder == "a") claimed = now;
        return holder == "a";
      },
      std::chrono::milliseconds(kLeaseMs) + 2s))
      << "rig " << of_b[0] << " not owned by node a within the lease + 2 s of the kill\n"
      << a_->describe();
  // Frames of both rigs resume, from node a: every frame before the lease ran out came
  // from node b (node a cannot have owned the rig before), every one after from node a.
  std::map<std::uint32_t, std::size_t> before;
  for (const std::uint32_t id : of_b) {
    std::lock_guard lock(mutex);
    before[id] =
        static_cast<std::size_t>(std::count_if(arrivals[id].begin(), arrivals[id].end(),
                                               [&](const Arrival& a) { return a.at < expired; }));
  }
  ASSERT_TRUE(eventually(
      [&] {
        return count(of_b[0]) >= before[of_b[0]] + 10 && count(of_b[1]) >= before[of_b[1]] + 10;
      },
      10s))
      << "frames did not resume\n"
      << a_->describe();
  replayed.signal(SIGINT);
  EXPECT_EQ(replayed.wait_for(10s), std::optional<int>(0)) << replayed.describe();
  stop.store(true);
  for (std::thread& t : receivers) t.join();

  // Same ids, names, binding and calibration on node a, which owns all now.
  const auto on_a = rigs_of(a_port_);
  ASSERT_EQ(on_a.size(), kClusterRigs);
  for (const std::uint32_t id : ids_) {
    ASSERT_EQ(on_a.count(id), 1u) << id;
    EXPECT_EQ(on_a.at(id).name(), names_[id]);
    EXPECT_EQ(on_a.at(id).source_id(), kSourceId);
    EXPECT_TRUE(on_a.at(id).is_calibrated()) << id;
  }
  for (const v1::RigInfo& rig : nats_control_->list_rigs()) EXPECT_EQ(rig.owner_node(), "a");

  // The sequences: a gap at the takeover, never one again, never from 0.
  test::Clock::time_point resumed = test::Clock::time_point::max();
  for (const std::uint32_t id : of_b) {
    const std::vector<Arrival>& seen = arrivals[id];
    const std::size_t first_after = before[id];
    ASSERT_LT(first_after, seen.size());
    ASSERT_GT(first_after, 0u);
    const std::uint64_t last_of_b = seen[first_after - 1].sequence;
    const std::uint64_t first_of_a = seen[first_after].sequence;
    EXPECT_GT(first_of_a, last_of_b + 1) << "rig " << id << ": no gap at the takeover";
    // Node a continues after the sequence node b recorded last (at most its last frame,
    // past 0) + kTakeoverSequenceGap (server/cluster_node.h, 65536).
    EXPECT_LE(first_of_a, last_of_b + 65536 + 1) << "rig " << id;
    EXPECT_GT(first_of_a, 65536u + 1) << "rig " << id << ": node b recorded no sequence";
    for (std::size_t i = 1; i < seen.size(); ++i)
      EXPECT_GT(seen[i].sequence, seen[i - 1].sequence) << "rig " << id << " at " << i;
    resumed = std::min(resumed, seen[first_after].at);
    std::cout << "rig " << id << ": last sequence from node b " << last_of_b
              << ", first from node a " << first_of_a << "\n";
  }
  const auto ms = [](test::Clock::duration d) {
    return std::chrono::duration_cast<std::chrono::milliseconds>(d).count();
  };
  std::cout << "takeover (lease " << kLeaseMs << " ms): lease ran out " << ms(expired - killed)
            << " ms after the SIGKILL; node a owned the rig " << ms(claimed - expired)
            << " ms after that; frames resumed " << ms(resumed - killed) << " ms after the kill, "
            << ms(resumed - expired) << " ms after the lease ran out\n";
}

// A port nothing listens on: bound to an ephemeral one, then closed.
std::uint16_t unused_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof address);
  socklen_t size = sizeof address;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &size);
  ::close(fd);
  return ntohs(address.sin_port);
}

// The daemon with an unreachable NATS server fails at start, clearly, as it does for a
// port it cannot bind: nothing would be published and no one told. (Once connected,
// libnats reconnects for ever.) The message names the URL without its password.
TEST(NatsStartTest, AnUnreachableNatsServerStopsTheDaemonAtStartNamingIt) {
  const fs::path dir = test::scratch_dir("facerelay_nats_start_test");
  const std::string address = "127.0.0.1:" + std::to_string(unused_port());
  // With a user and password in the URL: they are never printed.
  const std::string url = "nats://facerelay:s3cret@" + address;
  Child daemon(
      {FACERELAYD_EXE, "--udp-port", "0", "--tcp-port", "0", "--metrics-port", "0", "--nats", url},
      dir / "daemon.out", dir / "daemon.err");
  const std::optional<int> status = daemon.wait_for(20s);
  ASSERT_EQ(status, std::optional<int>(1)) << daemon.describe();
  EXPECT_EQ(daemon.out().find("listening"), std::string::npos) << daemon.describe();
  EXPECT_NE(daemon.err().find("cannot connect to NATS at 'nats://***@" + address + "'"),
            std::string::npos)
      << daemon.describe();
  EXPECT_EQ(daemon.err().find("s3cret"), std::string::npos) << daemon.describe();
}

}  // namespace
}  // namespace facerelay
