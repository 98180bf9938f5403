// The NATS subjects of protocol version 1 (proto/wire/nats_subjects.h) and the message
// bytes they carry (wire::delimited_body).

#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "proto/facerelay.pb.h"
#include "proto/wire/framing.h"
#include "proto/wire/nats_subjects.h"

namespace facerelay::wire {
namespace {

TEST(NatsSubjects, PlainNamesAreTheirOwnTokenAndOthersAreEscaped) {
  EXPECT_EQ(nats_subject_token("target_a"), "target_a");
  EXPECT_EQ(nats_subject_token("Head-2"), "Head-2");
  EXPECT_EQ(nats_subject_token("head a.1"), "head~20a~2E1");
  EXPECT_EQ(nats_subject_token("*>"), "~2A~3E");
  EXPECT_EQ(nats_subject_token("~"), "~7E");  // the escape itself, so tokens stay distinct
  EXPECT_EQ(nats_subject_token("\xc3\xa9"), "~C3~A9");
  EXPECT_EQ(nats_subject_token(""), "");
}

TEST(NatsSubjects, TokensHoldNoSubjectSeparatorAndNoTwoNamesShareOne) {
  const std::vector<std::string> names = {
      "a.b", "a~2Eb", "a b", "a~20b", "a*", "a>", "a\tb",
      "a",   "A",     "a_b", "a-b",   "~",  "~~", std::string("a\0b", 3)};
  std::set<std::string> tokens;
  for (const std::string& name : names) {
    const std::string token = nats_subject_token(name);
    EXPECT_EQ(token.find_first_of(".*> \t\r\n"), std::string::npos) << token;
    EXPECT_TRUE(tokens.insert(token).second) << "'" << name << "' shares its token " << token;
  }
}

TEST(NatsSubjects, SubjectsAreVersionedPerSourceRigAndEncoding) {
  EXPECT_EQ(kNatsControlSubject, "facerelay.v1.control");
  EXPECT_EQ(nats_markers_subject(7), "facerelay.v1.source.7.markers");
  EXPECT_EQ(nats_node_control_subject("node-a"), "facerelay.v1.node.node-a.control");
  EXPECT_EQ(nats_node_control_subject("n.1"), "facerelay.v1.node.n~2E1.control");
  EXPECT_EQ(nats_rig_frames_subject("target_a", v1::VERTEX_ENCODING_FLOAT32),
            "facerelay.v1.rig.target_a.frames.float32");
  EXPECT_EQ(nats_rig_frames_subject("target_a", v1::VERTEX_ENCODING_UNSPECIFIED),
            "facerelay.v1.rig.target_a.frames.float32");
  EXPECT_EQ(nats_rig_frames_subject("my rig", v1::VERTEX_ENCODING_DELTA_INT16),
            "facerelay.v1.rig.my~20rig.frames.int16");
  EXPECT_EQ(nats_rig_frames_subject("r", v1::VERTEX_ENCODING_DRIVE),
            "facerelay.v1.rig.r.frames.drive");
  for (const v1::VertexEncoding e :
       {v1::VERTEX_ENCODING_FLOAT32, v1::VERTEX_ENCODING_DELTA_INT16, v1::VERTEX_ENCODING_DRIVE}) {
    EXPECT_EQ(nats_encoding_of(nats_encoding_token(e)), e);
  }
  EXPECT_FALSE(nats_encoding_of("float64"));
  EXPECT_FALSE(nats_encoding_of(""));
}

TEST(NatsSubjects, AMessageIsTheDelimitedBytesPastTheirPrefix) {
  // Payloads whose size takes 1, 2 and 3 varint bytes.
  for (const std::size_t size : {10u, 300u, 70000u}) {
    v1::Envelope envelope;
    envelope.mutable_vertex_frame()->set_payload(std::string(size, '\x5a'));
    std::string delimited;
    append_delimited(envelope, delimited);
    EXPECT_EQ(delimited_body(delimited), envelope.SerializeAsString()) << size;
  }
  EXPECT_EQ(delimited_body(""), "");
  EXPECT_EQ(delimited_body("\x80"), "");  // a prefix without its end
}

}  // namespace
}  // namespace facerelay::wire
