// The cluster's parts against a real nats-server with JetStream (tests/nats_server.h):
// leases in a key-value bucket whose TTL is the lease (server/cluster_lease.h): claimed by
// one node only, renewed, lost at once to a foreign write, run out when not renewed, and
// released for the next claim; the shared state (server/cluster_registry.h): rig files
// in pieces below max_payload, rig ids unique across nodes, names unique; the remote
// sources (server/remote_source.h): only wanted sources handed on, malformed messages,
// what libnats drops and a source that comes in at two nodes counted. Skipped when nats-server is
// not installed.

#include <nats/nats.h>

#include <atomic>
#include <chrono>
#include <iostream>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "core/errors.h"
#include "proto/wire/nats_subjects.h"
#include "server/bad_input.h"
#include "server/cluster_lease.h"
#include "server/cluster_registry.h"
#include "server/nats_connection.h"
#include "server/nats_kv.h"
#include "server/remote_source.h"
#include "tests/eventually.h"
#include "tests/nats_server.h"
#include "tests/test_data.h"
#include "tests/test_files.h"

namespace facerelay::test {
namespace {

using namespace std::chrono_literals;
using server::LeaseTable;
using server::NatsConnection;
using server::NatsKvBucket;

constexpr auto kLease = 600ms;

class ClusterTest : public ::testing::Test {
 protected:
  virtual std::string nats_config() const { return {}; }
  void SetUp() override {
    if (!NatsServer::is_installed()) GTEST_SKIP() << NatsServer::missing_reason();
    nats_ = std::make_unique<NatsServer>(
        scratch_dir("facerelay_cluster_test") /
            ::testing::UnitTest::GetInstance()->current_test_info()->name(),
        nats_config(), 0, true);
    ASSERT_FALSE(nats_->url().empty()) << nats_->error();
    a_ = std::make_unique<NatsConnection>(nats_->url(), "node-a", 1 << 20);
    b_ = std::make_unique<NatsConnection>(nats_->url(), "node-b", 1 << 20);
  }
  void TearDown() override {
    b_.reset();
    a_.reset();
    nats_.reset();
  }
  std::unique_ptr<NatsServer> nats_;
  std::unique_ptr<NatsConnection> a_;
  std::unique_ptr<NatsConnection> b_;
};

TEST_F(ClusterTest, ALeaseIsClaimedByOneNodeOnlyAndRenewedByItsHolder) {
  NatsKvBucket bucket_a(*a_, "leases", kLease);
  NatsKvBucket bucket_b(*b_, "leases", kLease);
  LeaseTable a(bucket_a, "a");
  LeaseTable b(bucket_b, "b");
  EXPECT_TRUE(a.claim("rig.1"));
  EXPECT_FALSE(b.claim("rig.1"));
  EXPECT_TRUE(b.claim("rig.2"));
  EXPECT_EQ(a.holder("rig.1"), "a");
  EXPECT_EQ(a.holder("rig.2"), "b");
  EXPECT_FALSE(a.holder("rig.3"));
  // Renewed every third of the lease for three leases: never free for b meanwhile.
  for (int i = 0; i < 9; ++i) {
    std::this_thread::sleep_for(kLease / 3);
    ASSERT_TRUE(a.renew("rig.1")) << i;
    EXPECT_FALSE(b.claim("rig.1")) << i;
  }
  EXPECT_TRUE(a.holds("rig.1"));
  EXPECT_FALSE(b.renew("rig.1"));  // b never held it
  EXPECT_EQ(a.held(), std::vector<std::string>{"rig.1"});
}

TEST_F(ClusterTest, ALeaseWrittenByAnotherIsLostAtTheNextRenewal) {
  NatsKvBucket bucket(*a_, "leases", kLease);
  NatsKvBucket foreign(*b_, "leases", kLease);
  LeaseTable a(bucket, "a");
  ASSERT_TRUE(a.claim("rig.1"));
  foreign.put("rig.1", "intruder");
  EXPECT_FALSE(a.renew("rig.1"));
  EXPECT_FALSE(a.holds("rig.1"));
  EXPECT_EQ(a.holder("rig.1"), "intruder");
  EXPECT_FALSE(a.claim("rig.1"));
}

TEST_F(ClusterTest, ALeaseNotRenewedRunsOutAndItsHoldersRenewalThenFails) {
  NatsKvBucket bucket_a(*a_, "leases", kLease);
  NatsKvBucket bucket_b(*b_, "leases", kLease);
  LeaseTable a(bucket_a, "a");
  LeaseTable b(bucket_b, "b");
  ASSERT_TRUE(a.claim("rig.1"));
  const auto claimed = std::chrono::steady_clock::now();
  ASSERT_TRUE(eventually([&] { return b.claim("rig.1"); }));
  const auto taken = std::chrono::steady_clock::now();
  // Not before the lease ran out: the bucket's TTL is the lease.
  EXPECT_GE(taken - claimed, kLease);
  std::cout << "a lease of " << kLease.count() << " ms claimed by another node after "
            << std::chrono::duration_cast<std::chrono::milliseconds>(taken - claimed).count()
            << " ms\n";
  EXPECT_FALSE(a.renew("rig.1"));
  EXPECT_EQ(b.holder("rig.1"), "b");
}

TEST_F(ClusterTest, AReleasedLeaseIsFreeForTheNextClaimAtOnce) {
  NatsKvBucket bucket_a(*a_, "leases", 60s);
  NatsKvBucket bucket_b(*b_, "leases", 60s);
  LeaseTable a(bucket_a, "a");
  LeaseTable b(bucket_b, "b");
  ASSERT_TRUE(a.claim("rig.1"));
  EXPECT_TRUE(a.release("rig.1"));
  EXPECT_FALSE(a.holder("rig.1"));
  EXPECT_TRUE(b.claim("rig.1"));
  // a's stale release cannot free b's lease.
  EXPECT_FALSE(a.release("rig.1"));
  EXPECT_EQ(a.holder("rig.1"), "b");
}

class ClusterSmallPayloadTest : public ClusterTest {
  std::string nats_config() const override { return "max_payload: 16384"; }
};

TEST_F(ClusterSmallPayloadTest, ARigFileIsStoredInPiecesAndReadBackWhole) {
  server::ClusterRegistry a(*a_, kLease);
  server::ClusterRegistry b(*b_, kLease);
  std::string bytes(100000, '\0');
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>((i * 131) % 251);
  const std::string key = a.store_rig_file(bytes);
  EXPECT_EQ(a.store_rig_file(bytes), key);  // the same content, the same key
  EXPECT_EQ(*b.load_rig_file(key), bytes);
  std::string other = bytes;
  other[5] ^= 1;
  EXPECT_NE(a.store_rig_file(other), key);
  // A piece that changed fails the CRC, a missing manifest is no file.
  NatsKvBucket files(*b_, "facerelay_rig_files", 0ms);
  files.put(key + ".1", std::string(100, 'x'));
  EXPECT_THROW(b.load_rig_file(key), IoError);
  EXPECT_THROW(b.load_rig_file("f1-0-0"), IoError);
}

TEST_F(ClusterTest, RigIdsAreUniqueAcrossNodesAndNamesAreTakenOnce) {
  server::ClusterRegistry a(*a_, kLease);
  server::ClusterRegistry b(*b_, kLease);
  std::vector<std::uint32_t> ids_a, ids_b;
  std::thread ta([&] {
    for (int i = 0; i < 30; ++i) ids_a.push_back(a.allocate_rig_id());
  });
  std::thread tb([&] {
    for (int i = 0; i < 30; ++i) ids_b.push_back(b.allocate_rig_id());
  });
  ta.join();
  tb.join();
  std::set<std::uint32_t> all(ids_a.begin(), ids_a.end());
  all.insert(ids_b.begin(), ids_b.end());
  EXPECT_EQ(all.size(), 60u);
  EXPECT_EQ(*all.begin(), 1u);
  EXPECT_EQ(*all.rbegin(), 60u);
  EXPECT_EQ(a.claim_name("head a.1", 7), 0u);
  EXPECT_EQ(b.claim_name("head a.1", 9), 7u);
  a.release_name("head a.1");
  EXPECT_EQ(b.claim_name("head a.1", 9), 0u);
}

/// Publishes on `subject` from a plain connection.
void publish(NatsConnection& connection, const std::string& subject, const std::string& bytes) {
  ASSERT_EQ(connection.publish(subject, bytes), "");
}

std::string frame_message(std::uint32_t source_id, std::uint64_t sequence) {
  v1::Envelope envelope;
  envelope.mutable_marker_frame()->set_source_id(source_id);
  envelope.mutable_marker_frame()->set_sequence(sequence);
  return envelope.SerializeAsString();
}

TEST_F(ClusterTest, RemoteSourcesHandOnTheWantedSourcesAndCountWhatIsMalformed) {
  server::BadInputCounters bad_input;
  std::atomic<int> descriptions{0};
  std::mutex mutex;
  std::vector<std::pair<std::uint32_t, std::uint64_t>> frames;
  server::RemoteSources remote(*a_,
                               {[&](const v1::StreamDescription&) { ++descriptions; },
                                [&](const v1::MarkerFrame& f) {
                                  std::lock_guard lock(mutex);
                                  frames.emplace_back(f.source_id(), f.sequence());
                                }},
                               bad_input);
  remote.set_wanted({7});
  natsConnection_Flush(a_->native());
  v1::Envelope description;
  description.mutable_stream_description()->set_source_id(7);
  publish(*b_, wire::nats_markers_subject(7), description.SerializeAsString());
  publish(*b_, wire::nats_markers_subject(7), frame_message(7, 1));
  publish(*b_, wire::nats_markers_subject(8), frame_message(8, 1));  // not wanted
  publish(*b_, wire::nats_markers_subject(7), frame_message(9, 2));  // names another source
  publish(*b_, wire::nats_markers_subject(7), "\xff\xff not an envelope");
  publish(*b_, wire::nats_markers_subject(7), frame_message(7, 3));
  ASSERT_TRUE(eventually([&] {
    std::lock_guard lock(mutex);
    return frames.size() == 2;
  }));
  EXPECT_EQ(descriptions.load(), 1);
  {
    std::lock_guard lock(mutex);
    EXPECT_EQ(frames[0], std::make_pair(7u, std::uint64_t{1}));
    EXPECT_EQ(frames[1], std::make_pair(7u, std::uint64_t{3}));
  }
  EXPECT_EQ(bad_input.count(server::BadInput::kMalformedEnvelope), 2u);
  EXPECT_EQ(remote.messages(), 3u);
  EXPECT_EQ(server::markers_subject_source("facerelay.v1.source.12.markers"), 12u);
  EXPECT_FALSE(server::markers_subject_source("facerelay.v1.source.x.markers"));
  EXPECT_FALSE(server::markers_subject_source("facerelay.v1.rig.a.frames.float32"));
}

TEST_F(ClusterTest, ASourceThatAlsoComesInHereIsAConflictAndItsRemoteFramesAreDropped) {
  server::BadInputCounters bad_input;
  std::atomic<int> handed{0};
  server::RemoteSources remote(
      *a_, {[](const v1::StreamDescription&) {}, [&](const v1::MarkerFrame&) { ++handed; }},
      bad_input);
  remote.set_wanted({7, 8});
  remote.note_local(7);  // source 7 comes in at this node too
  natsConnection_Flush(a_->native());
  publish(*b_, wire::nats_markers_subject(7), frame_message(7, 1));
  publish(*b_, wire::nats_markers_subject(8), frame_message(8, 1));
  publish(*b_, wire::nats_markers_subject(9), frame_message(9, 1));  // not wanted, not local
  ASSERT_TRUE(eventually([&] {
    return handed.load() == 1 && bad_input.count(server::BadInput::kSourceIdConflict) == 1;
  })) << handed.load()
      << " handed on";
  EXPECT_EQ(server::bad_input_name(server::BadInput::kSourceIdConflict), "source_id_conflict");
}

TEST_F(ClusterTest, WhatARemoteSourceCannotTakeFastEnoughIsDroppedAndCounted) {
  server::BadInputCounters bad_input;
  std::atomic<int> handed{0};
  // A sink slower than the burst and room for 4 messages in libnats.
  server::RemoteSources remote(*a_,
                               {[](const v1::StreamDescription&) {},
                                [&](const v1::MarkerFrame&) {
                                  std::this_thread::sleep_for(5ms);
                                  ++handed;
                                }},
                               bad_input, 4);
  remote.set_wanted({7});
  natsConnection_Flush(a_->native());
  constexpr int kBurst = 200;
  for (int i = 1; i <= kBurst; ++i)
    publish(*b_, wire::nats_markers_subject(7), frame_message(7, i));
  natsConnection_Flush(b_->native());
  ASSERT_TRUE(eventually([&] {
    return handed.load() +
               static_cast<int>(bad_input.count(server::BadInput::kRemoteSourceDropped)) ==
           kBurst;
  })) << handed.load()
      << " handed on, " << bad_input.count(server::BadInput::kRemoteSourceDropped) << " dropped";
  EXPECT_GT(bad_input.count(server::BadInput::kRemoteSourceDropped), 0u);
  EXPECT_EQ(server::bad_input_name(server::BadInput::kRemoteSourceDropped),
            "remote_source_dropped");
}

}  // namespace
}  // namespace facerelay::test
