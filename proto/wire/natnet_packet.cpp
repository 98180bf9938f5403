#include "proto/wire/natnet_packet.h"

#include <cstring>
#include <limits>
#include <stdexcept>
#include <utility>

namespace facerelay::wire::natnet {
namespace {

constexpr std::size_t kHeaderBytes = 4;
constexpr std::size_t kNameBytes = 256;
constexpr std::size_t kRigidBodyBytes = 4 + 12 + 16 + 4 + 2;
constexpr std::size_t kLabeledMarkerBytes = 4 + 12 + 4 + 2 + 4;
constexpr std::size_t kAssetMarkerBytes = kLabeledMarkerBytes;
constexpr std::size_t kConnectBytes = 270;

// Bounds-checked little-endian reads over a payload. A failed read sets `status` and
// every later read fails too, so a decoder checks once per block.
class Reader {
 public:
  explicit Reader(std::string_view bytes) : bytes_(bytes) {}

  bool ok() const { return status_ == DecodeStatus::kOk; }
  DecodeStatus status() const { return status_; }
  std::size_t offset() const { return offset_; }
  std::size_t left() const { return ok() ? bytes_.size() - offset_ : 0; }
  void fail(DecodeStatus status) {
    if (ok()) status_ = status;
  }

  template <class T>
  T read() {
    T value{};
    if (!ok() || left() < sizeof(T)) {
      fail(DecodeStatus::kTruncated);
      return value;
    }
    std::memcpy(&value, bytes_.data() + offset_, sizeof(T));  // little-endian host (x86, ARM)
    offset_ += sizeof(T);
    return value;
  }

  void skip(std::size_t n) {
    if (!ok() || left() < n) return fail(DecodeStatus::kTruncated);
    offset_ += n;
  }

  // A NUL-terminated string; its NUL must be inside the payload.
  std::string_view string() {
    if (!ok()) return {};
    const std::size_t end = bytes_.find('\0', offset_);
    if (end == std::string_view::npos) {
      fail(DecodeStatus::kTruncated);
      return {};
    }
    const std::string_view s = bytes_.substr(offset_, end - offset_);
    offset_ = end + 1;
    return s;
  }

  // A count of items of at least `item_bytes` each: negative, or more than the bytes left
  // can hold, is kWrongCount.
  std::size_t count(std::size_t item_bytes) {
    const std::int32_t n = read<std::int32_t>();
    if (!ok()) return 0;
    if (n < 0 || (item_bytes > 0 && static_cast<std::size_t>(n) > left() / item_bytes) ||
        (item_bytes == 0 && static_cast<std::size_t>(n) > left())) {
      fail(DecodeStatus::kWrongCount);
      return 0;
    }
    return static_cast<std::size_t>(n);
  }

 private:
  std::string_view bytes_;
  std::size_t offset_ = 0;
  DecodeStatus status_ = DecodeStatus::kOk;
};

// A 4.1+ block: its byte size after the count, checked against what its items took.
class SizedBlock {
 public:
  SizedBlock(Reader& in, bool has_size) : in_(in), has_size_(has_size) {
    if (!has_size_) return;
    const std::int32_t size = in_.read<std::int32_t>();
    if (!in_.ok()) return;
    if (size < 0 || static_cast<std::size_t>(size) > in_.left()) {
      in_.fail(DecodeStatus::kWrongCount);
      return;
    }
    size_ = static_cast<std::size_t>(size);
    start_ = in_.offset();
  }
  // After the items: the size must be what they took.
  void finish() {
    if (has_size_ && in_.ok() && in_.offset() - start_ != size_)
      in_.fail(DecodeStatus::kWrongCount);
  }

 private:
  Reader& in_;
  bool has_size_;
  std::size_t size_ = 0;
  std::size_t start_ = 0;
};

void skip_rigid_bodies(Reader& in, std::size_t count) {
  for (std::size_t i = 0; i < count && in.ok(); ++i) in.skip(kRigidBodyBytes);
}

// Force plates and devices share their layout: id, channels, per channel n floats.
void skip_channel_items(Reader& in, bool has_size) {
  const std::size_t count = in.count(8);
  SizedBlock block(in, has_size);
  for (std::size_t i = 0; i < count && in.ok(); ++i) {
    in.skip(4);
    const std::size_t channels = in.count(4);
    for (std::size_t c = 0; c < channels && in.ok(); ++c) in.skip(4 * in.count(4));
  }
  block.finish();
}

// A rigid body description (type 1, also a skeleton's bone), 3.x and 4.x.
void skip_rigid_body_description(Reader& in, const Version& version) {
  in.string();
  in.skip(4 + 4 + 12);
  const std::size_t markers = in.count(16);
  in.skip(markers * 16);
  if (version.major >= 4) {
    for (std::size_t m = 0; m < markers && in.ok(); ++m) in.string();
  }
}

// Writes little-endian values into a datagram; the header's byte count is patched last.
class Writer {
 public:
  explicit Writer(MessageId id) {
    put<std::uint16_t>(static_cast<std::uint16_t>(id));
    put<std::uint16_t>(0);
  }
  template <class T>
  void put(T value) {
    char bytes[sizeof(T)];
    std::memcpy(bytes, &value, sizeof(T));
    out_.append(bytes, sizeof(T));
  }
  void put_string(std::string_view s) {
    out_.append(s.data(), s.size());
    out_.push_back('\0');
  }
  void put_bytes(std::string_view s) { out_.append(s); }
  std::size_t size() const { return out_.size(); }
  // Overwrites the int32 at `offset` (a 4.1 block size reserved earlier).
  void patch_int32(std::size_t offset, std::int32_t value) {
    std::memcpy(out_.data() + offset, &value, sizeof value);
  }
  std::string finish() {
    const std::size_t payload = out_.size() - kHeaderBytes;
    if (payload > std::numeric_limits<std::uint16_t>::max()) {
      throw std::length_error("natnet: a payload of " + std::to_string(payload) +
                              " bytes does not fit the header's 16-bit byte count");
    }
    const auto n = static_cast<std::uint16_t>(payload);
    std::memcpy(out_.data() + 2, &n, sizeof n);
    return std::move(out_);
  }

 private:
  std::string out_;
};

// A 4.1+ block size: reserved after the count, patched once the items are written.
class SizedWrite {
 public:
  SizedWrite(Writer& out, bool has_size) : out_(out), has_size_(has_size) {
    if (!has_size_) return;
    at_ = out_.size();
    out_.put<std::int32_t>(0);
  }
  ~SizedWrite() {
    if (has_size_) out_.patch_int32(at_, static_cast<std::int32_t>(out_.size() - at_ - 4));
  }
  SizedWrite(const SizedWrite&) = delete;
  SizedWrite& operator=(const SizedWrite&) = delete;

 private:
  Writer& out_;
  bool has_size_;
  std::size_t at_ = 0;
};

// An empty block: count 0 and, from 4.1, size 0.
void put_empty_block(Writer& out, bool has_size) {
  out.put<std::int32_t>(0);
  if (has_size) out.put<std::int32_t>(0);
}

}  // namespace

std::string version_name(const Version& v) {
  return std::to_string(v.major) + "." + std::to_string(v.minor) + "." + std::to_string(v.build) +
         "." + std::to_string(v.revision);
}

std::string_view decode_status_name(DecodeStatus status) {
  switch (status) {
    case DecodeStatus::kOk:
      return "ok";
    case DecodeStatus::kShort:
      return "short";
    case DecodeStatus::kTruncated:
      return "truncated";
    case DecodeStatus::kWrongVersion:
      return "wrong_version";
    case DecodeStatus::kWrongCount:
      return "wrong_count";
    case DecodeStatus::kUnknownMessage:
      return "unknown_message";
  }
  return "unknown";
}

DecodeStatus decode_packet(std::string_view datagram, Packet& out) {
  if (datagram.size() < kHeaderBytes) return DecodeStatus::kShort;
  std::uint16_t id = 0;
  std::uint16_t bytes = 0;
  std::memcpy(&id, datagram.data(), 2);
  std::memcpy(&bytes, datagram.data() + 2, 2);
  if (datagram.size() - kHeaderBytes < bytes) return DecodeStatus::kTruncated;
  out.id = static_cast<MessageId>(id);
  out.payload = datagram.substr(kHeaderBytes, bytes);
  return DecodeStatus::kOk;
}

DecodeStatus decode_server_info(std::string_view payload, ServerInfo& out) {
  Reader in(payload);
  if (payload.size() < kNameBytes + 8) return DecodeStatus::kTruncated;
  const std::string_view name = payload.substr(0, kNameBytes);
  out.application_name = std::string(name.substr(0, name.find('\0')));
  in.skip(kNameBytes);
  for (std::uint8_t& b : out.application_version) b = in.read<std::uint8_t>();
  out.natnet_version.major = in.read<std::uint8_t>();
  out.natnet_version.minor = in.read<std::uint8_t>();
  out.natnet_version.build = in.read<std::uint8_t>();
  out.natnet_version.revision = in.read<std::uint8_t>();
  if (out.natnet_version.major >= 3) {
    out.high_resolution_clock_frequency = in.read<std::uint64_t>();
    out.data_port = in.read<std::uint16_t>();
    out.is_multicast = in.read<std::uint8_t>() != 0;
    for (std::uint8_t& b : out.multicast_group) b = in.read<std::uint8_t>();
  }
  return in.status();
}

DecodeStatus decode_connect(std::string_view payload, Version& requested) {
  if (payload.size() < kConnectBytes) return DecodeStatus::kTruncated;
  requested.major = static_cast<std::uint8_t>(payload[265]);
  requested.minor = static_cast<std::uint8_t>(payload[266]);
  requested.build = static_cast<std::uint8_t>(payload[267]);
  requested.revision = static_cast<std::uint8_t>(payload[268]);
  return DecodeStatus::kOk;
}

DecodeStatus decode_model_definitions(std::string_view payload, const Version& version,
                                      ModelDefinitions& out) {
  if (!version.is_supported()) return DecodeStatus::kWrongVersion;
  out.marker_sets.clear();
  out.is_complete = true;
  const bool has_sizes = version.is_at_least(4, 1);
  Reader in(payload);
  const std::size_t datasets = in.count(has_sizes ? 8 : 4);
  for (std::size_t d = 0; d < datasets && in.ok(); ++d) {
    const std::int32_t type = in.read<std::int32_t>();
    std::size_t size = 0;
    std::size_t start = 0;
    if (has_sizes) {
      const std::int32_t s = in.read<std::int32_t>();
      if (!in.ok()) break;
      if (s < 0 || static_cast<std::size_t>(s) > in.left()) return DecodeStatus::kWrongCount;
      size = static_cast<std::size_t>(s);
      start = in.offset();
    }
    if (!in.ok()) break;
    switch (type) {
      case 0: {  // marker set
        MarkerSetDefinition set;
        set.name = std::string(in.string());
        const std::size_t markers = in.count(1);
        for (std::size_t m = 0; m < markers && in.ok(); ++m)
          set.marker_names.emplace_back(in.string());
        if (in.ok()) out.marker_sets.push_back(std::move(set));
        break;
      }
      case 1:  // rigid body
        skip_rigid_body_description(in, version);
        break;
      case 2: {  // skeleton
        in.string();
        in.skip(4);
        const std::size_t bones = in.count(1);
        for (std::size_t b = 0; b < bones && in.ok(); ++b) skip_rigid_body_description(in, version);
        break;
      }
      case 5:  // camera
        in.string();
        in.skip(12 + 16);
        break;
      default:
        if (!has_sizes) {
          out.is_complete = false;
          return in.status();
        }
        in.skip(size);
        break;
    }
    if (has_sizes && in.ok() && in.offset() - start != size) return DecodeStatus::kWrongCount;
  }
  return in.status();
}

DecodeStatus decode_frame_of_data(std::string_view payload, const Version& version,
                                  FrameOfData& out) {
  if (!version.is_supported()) return DecodeStatus::kWrongVersion;
  const bool has_sizes = version.is_at_least(4, 1);
  Reader in(payload);
  out.frame_number = in.read<std::int32_t>();

  // Marker sets: name, n, n positions.
  {
    const std::size_t sets = in.count(5);
    SizedBlock block(in, has_sizes);
    std::size_t kept = 0;
    for (std::size_t s = 0; s < sets && in.ok(); ++s) {
      const std::string_view name = in.string();
      const std::size_t markers = in.count(12);
      if (!in.ok()) break;
      if (kept == out.marker_sets.size()) out.marker_sets.emplace_back();
      auto& [set_name, positions] = out.marker_sets[kept++];
      set_name.assign(name);
      positions.resize(3 * markers);
      for (float& p : positions) p = in.read<float>();
    }
    out.marker_sets.resize(kept);
    block.finish();
  }
  // Legacy "other" markers.
  {
    const std::size_t others = in.count(12);
    SizedBlock block(in, has_sizes);
    in.skip(12 * others);
    block.finish();
  }
  // Rigid bodies.
  {
    const std::size_t bodies = in.count(kRigidBodyBytes);
    SizedBlock block(in, has_sizes);
    skip_rigid_bodies(in, bodies);
    block.finish();
  }
  // Skeletons.
  {
    const std::size_t skeletons = in.count(8);
    SizedBlock block(in, has_sizes);
    for (std::size_t s = 0; s < skeletons && in.ok(); ++s) {
      in.skip(4);
      skip_rigid_bodies(in, in.count(kRigidBodyBytes));
    }
    block.finish();
  }
  // Assets (4.1 and later).
  if (has_sizes) {
    const std::size_t assets = in.count(12);
    SizedBlock block(in, true);
    for (std::size_t a = 0; a < assets && in.ok(); ++a) {
      in.skip(4);
      skip_rigid_bodies(in, in.count(kRigidBodyBytes));
      in.skip(kAssetMarkerBytes * in.count(kAssetMarkerBytes));
    }
    block.finish();
  }
  // Labeled markers.
  {
    const std::size_t markers = in.count(kLabeledMarkerBytes);
    SizedBlock block(in, has_sizes);
    out.labeled_markers.resize(markers);
    for (LabeledMarker& m : out.labeled_markers) {
      m.id = in.read<std::int32_t>();
      m.x_m = in.read<float>();
      m.y_m = in.read<float>();
      m.z_m = in.read<float>();
      m.size_m = in.read<float>();
      m.params = in.read<std::int16_t>();
      m.residual_m = in.read<float>();
    }
    block.finish();
  }
  skip_channel_items(in, has_sizes);  // force plates
  skip_channel_items(in, has_sizes);  // devices

  out.timecode = in.read<std::uint32_t>();
  out.timecode_subframe = in.read<std::uint32_t>();
  out.timestamp_s = in.read<double>();
  out.camera_mid_exposure_ticks = in.read<std::uint64_t>();
  out.camera_data_received_ticks = in.read<std::uint64_t>();
  out.transmit_ticks = in.read<std::uint64_t>();
  out.precision_timestamp_s = 0;
  out.precision_timestamp_fraction = 0;
  if (version.major >= 4) {
    out.precision_timestamp_s = in.read<std::uint32_t>();
    out.precision_timestamp_fraction = in.read<std::uint32_t>();
  }
  out.params = in.read<std::int16_t>();
  // The end-of-data tag is optional.
  return in.status();
}

std::string encode_connect(const Version& requested) {
  Writer out(MessageId::kConnect);
  std::string body(kConnectBytes, '\0');
  body.replace(0, 4, "Ping");
  body[265] = static_cast<char>(requested.major);
  body[266] = static_cast<char>(requested.minor);
  body[267] = static_cast<char>(requested.build);
  body[268] = static_cast<char>(requested.revision);
  out.put_bytes(body);
  out.put<std::uint8_t>(0);
  return out.finish();
}

std::string encode_keep_alive() { return Writer(MessageId::kKeepAlive).finish(); }

std::string encode_request_model_definitions() {
  return Writer(MessageId::kRequestModelDef).finish();
}

std::string encode_server_info(const ServerInfo& info) {
  Writer out(MessageId::kServerInfo);
  std::string name(kNameBytes, '\0');
  name.replace(0, std::min(info.application_name.size(), kNameBytes - 1), info.application_name, 0,
               kNameBytes - 1);
  out.put_bytes(name);
  for (const std::uint8_t b : info.application_version) out.put(b);
  out.put(info.natnet_version.major);
  out.put(info.natnet_version.minor);
  out.put(info.natnet_version.build);
  out.put(info.natnet_version.revision);
  if (info.natnet_version.major >= 3) {
    out.put(info.high_resolution_clock_frequency);
    out.put(info.data_port);
    out.put<std::uint8_t>(info.is_multicast ? 1 : 0);
    for (const std::uint8_t b : info.multicast_group) out.put(b);
  }
  return out.finish();
}

std::string encode_model_definitions(const ModelDefinitions& definitions, const Version& version) {
  const bool has_sizes = version.is_at_least(4, 1);
  Writer out(MessageId::kModelDef);
  out.put(static_cast<std::int32_t>(definitions.marker_sets.size()));
  for (const MarkerSetDefinition& set : definitions.marker_sets) {
    out.put<std::int32_t>(0);
    SizedWrite size(out, has_sizes);
    out.put_string(set.name);
    out.put(static_cast<std::int32_t>(set.marker_names.size()));
    for (const std::string& name : set.marker_names) out.put_string(name);
  }
  return out.finish();
}

std::string encode_frame_of_data(const FrameOfData& frame, const Version& version) {
  const bool has_sizes = version.is_at_least(4, 1);
  Writer out(MessageId::kFrameOfData);
  out.put(frame.frame_number);
  {
    out.put(static_cast<std::int32_t>(frame.marker_sets.size()));
    SizedWrite size(out, has_sizes);
    for (const auto& [name, positions] : frame.marker_sets) {
      out.put_string(name);
      out.put(static_cast<std::int32_t>(positions.size() / 3));
      for (std::size_t i = 0; i < positions.size() / 3 * 3; ++i) out.put(positions[i]);
    }
  }
  put_empty_block(out, has_sizes);            // legacy other markers
  put_empty_block(out, has_sizes);            // rigid bodies
  put_empty_block(out, has_sizes);            // skeletons
  if (has_sizes) put_empty_block(out, true);  // assets
  {
    out.put(static_cast<std::int32_t>(frame.labeled_markers.size()));
    SizedWrite size(out, has_sizes);
    for (const LabeledMarker& m : frame.labeled_markers) {
      out.put(m.id);
      out.put(m.x_m);
      out.put(m.y_m);
      out.put(m.z_m);
      out.put(m.size_m);
      out.put(m.params);
      out.put(m.residual_m);
    }
  }
  put_empty_block(out, has_sizes);  // force plates
  put_empty_block(out, has_sizes);  // devices
  out.put(frame.timecode);
  out.put(frame.timecode_subframe);
  out.put(frame.timestamp_s);
  out.put(frame.camera_mid_exposure_ticks);
  out.put(frame.camera_data_received_ticks);
  out.put(frame.transmit_ticks);
  if (version.major >= 4) {
    out.put(frame.precision_timestamp_s);
    out.put(frame.precision_timestamp_fraction);
  }
  out.put(frame.params);
  out.put<std::int32_t>(0);  // end of data
  return out.finish();
}

}  // namespace facerelay::wire::natnet
