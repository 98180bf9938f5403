#include "server/options.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <thread>

#include <boost/program_options.hpp>

#include "proto/wire/nats_subjects.h"

namespace facerelay::server {
namespace {

namespace po = boost::program_options;

// One configurable field: its config key (the flag is the key with '-' for '_'), its
// help line and how a textual value is stored into the options.
struct Field {
  const char* key;
  const char* help;
  std::function<void(const std::string& value, const std::string& where, ServerOptions&)> set;
};

std::string flag_of(const char* key) {
  std::string flag = key;
  for (char& c : flag) {
    if (c == '_') c = '-';
  }
  return flag;
}

std::uint64_t parse_unsigned(const std::string& value, std::uint64_t min, std::uint64_t max,
                             const std::string& where) {
  std::uint64_t parsed = 0;
  const char* const end = value.data() + value.size();
  const auto [ptr, ec] = std::from_chars(value.data(), end, parsed);
  if (value.empty() || ec != std::errc() || ptr != end || parsed < min || parsed > max) {
    throw OptionsError(where + ": '" + value + "' is not an integer in [" + std::to_string(min) +
                       ", " + std::to_string(max) + "]");
  }
  return parsed;
}

double parse_positive(const std::string& value, const std::string& where, bool is_zero_allowed) {
  double parsed = 0.0;
  const char* const end = value.data() + value.size();
  const auto [ptr, ec] = std::from_chars(value.data(), end, parsed);
  if (value.empty() || ec != std::errc() || ptr != end || !std::isfinite(parsed) || parsed < 0.0 ||
      (parsed == 0.0 && !is_zero_allowed)) {
    throw OptionsError(where + ": '" + value + "' is not a " +
                       (is_zero_allowed ? "non-negative" : "positive") + " number");
  }
  return parsed;
}

std::uint16_t parse_port(const std::string& value, const std::string& where) {
  return static_cast<std::uint16_t>(parse_unsigned(value, 0, 65535, where));
}

const std::vector<Field>& fields() {
  static const std::vector<Field> table = {
      {"bind_address", "address every socket binds to (default 127.0.0.1)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         if (v.empty()) throw OptionsError(where + ": empty address");
         o.bind_address = v;
       }},
      {"udp_port", "UDP ingest port, 0 = ephemeral (default 7400)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.udp_port = parse_port(v, where);
       }},
      {"tcp_port", "TCP port: control, ingest, subscribers; 0 = ephemeral (default 7401)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.tcp_port = parse_port(v, where);
       }},
      {"metrics_port", "metrics HTTP port, 0 = ephemeral (default 7402)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.metrics_port = parse_port(v, where);
       }},
      {"viewer_directory", "folder of the built viewer served on the HTTP port (empty: none)",
       [](const std::string& v, const std::string&, ServerOptions& o) { o.viewer_directory = v; }},
      {"max_websocket_connections", "WebSocket connections (/ws on the HTTP port) at once (32)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.max_websocket_connections = parse_unsigned(v, 1, 1u << 16, where);
       }},
      {"state_directory", "where the rig registry is saved (empty: nothing persisted)",
       [](const std::string& v, const std::string&, ServerOptions& o) { o.state_directory = v; }},
      {"worker_threads", "I/O and rig threads (default: hardware concurrency)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.worker_threads = parse_unsigned(v, 1, 1024, where);
       }},
      {"subscriber_queue_depth", "frames queued per subscriber before the oldest drops (8)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.subscriber_queue_depth = parse_unsigned(v, 1, 4096, where);
       }},
      {"max_connections", "TCP connections at once; more are refused (256)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.max_connections = parse_unsigned(v, 1, 1u << 20, where);
       }},
      {"max_message_size", "largest envelope but a rig upload, bytes (1048576)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.max_message_size = parse_unsigned(v, 1024, 1u << 30, where);
       }},
      {"max_upload_size", "largest register_rig upload envelope, bytes (67108864)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.max_upload_size = parse_unsigned(v, 1024, 1u << 30, where);
       }},
      {"max_buffered_bytes", "incomplete-message bytes over all connections (268435456)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.max_buffered_bytes = parse_unsigned(v, 1024, std::uint64_t{1} << 40, where);
       }},
      {"max_reply_bytes", "reply bytes queued per connection before it is closed (16777216)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.max_reply_bytes = parse_unsigned(v, 1024, std::uint64_t{1} << 40, where);
       }},
      {"handshake_timeout_ms", "ms to send Hello (5000)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.handshake_timeout = std::chrono::milliseconds(parse_unsigned(v, 10, 86400000, where));
       }},
      {"message_timeout_ms", "ms for a started message to complete (30000)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.message_timeout = std::chrono::milliseconds(parse_unsigned(v, 10, 86400000, where));
       }},
      {"idle_timeout_ms", "ms a silent non-subscriber connection is kept (600000)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.idle_timeout = std::chrono::milliseconds(parse_unsigned(v, 10, 86400000, where));
       }},
      {"control_token_file", "file with the control token (empty: control from loopback only)",
       [](const std::string& v, const std::string&, ServerOptions& o) {
         o.control_token_file = v;
       }},
      {"rig_directory", "the folder register_rig may read rig_path from (empty: none)",
       [](const std::string& v, const std::string&, ServerOptions& o) { o.rig_directory = v; }},
      {"max_rig_file_size", "largest rig file read from the rig directory, bytes (268435456)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.max_rig_file_size = parse_unsigned(v, 16, std::uint64_t{1} << 40, where);
       }},
      {"marker_range_factor", "neutral radii a marker may lie from the frame's median (10)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.marker_range_factor = static_cast<std::uint32_t>(parse_unsigned(v, 1, 1000000, where));
       }},
      {"max_marker_coordinate_m", "largest plausible marker coordinate, metres (1000)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.max_marker_coordinate_m =
             static_cast<std::uint32_t>(parse_unsigned(v, 1, 1000000000, where));
       }},
      {"max_sequence_jump", "sequence distance beyond which a frame is a jump (65536)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.max_sequence_jump = parse_unsigned(v, 64, std::uint64_t{1} << 62, where);
       }},
      {"marker_filter", "causal filter of every source's markers: one-euro or none (one-euro)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         if (v == "one-euro") {
           o.marker_filter = MarkerFilter::one_euro;
         } else if (v == "none") {
           o.marker_filter = MarkerFilter::none;
         } else {
           throw OptionsError(where + ": '" + v + "' is neither one-euro nor none");
         }
       }},
      {"marker_filter_min_cutoff_hz", "the marker filter's cutoff at rest, Hz (6)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.marker_filter_options.min_cutoff_hz = parse_positive(v, where, false);
       }},
      {"marker_filter_beta", "the marker filter's cutoff growth, Hz per mm/s (0.6)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.marker_filter_options.beta_per_mm_s = parse_positive(v, where, true);
       }},
      {"marker_filter_d_cutoff_hz", "the cutoff of the marker filter's speed, Hz (1.5)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.marker_filter_options.d_cutoff_hz = parse_positive(v, where, false);
       }},
      {"live_link_face_port", "UDP port of Live Link Face (the app's 11111), 0 = ephemeral (off)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         if (v == "off") {
           o.live_link_face_port.reset();
         } else {
           o.live_link_face_port = parse_port(v, where);
         }
       }},
      {"face_kit_directory", "the ICT face kit Live Link Face curves drive (needed with its port)",
       [](const std::string& v, const std::string&, ServerOptions& o) {
         o.face_kit_directory = v;
       }},
      {"face_kit_layout", "marker layout on the kit (default KIT/markers/ict39.json)",
       [](const std::string& v, const std::string&, ServerOptions& o) { o.face_kit_layout = v; }},
      {"face_kit_actor", "the actor's identity OBJ (default KIT/identities/actor.obj)",
       [](const std::string& v, const std::string&, ServerOptions& o) { o.face_kit_actor = v; }},
      {"live_link_face_source_id", "source id of the first Live Link Face device (1000)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.live_link_face_source_id =
             static_cast<std::uint32_t>(parse_unsigned(v, 1, 0xffffffffu - 1024, where));
       }},
      {"live_link_face_max_devices", "Live Link Face devices kept at once (8)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.live_link_face_max_devices = parse_unsigned(v, 1, 1024, where);
       }},
      {"live_link_face_timeout_ms", "ms of silence after which a device is stale (1000)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.live_link_face_timeout =
             std::chrono::milliseconds(parse_unsigned(v, 10, 86400000, where));
       }},
      // OptiTrack NatNet client.
      {"natnet_server", "NatNet server (Motive) HOST[:PORT] to read markers from (empty: none)",
       [](const std::string& v, const std::string&, ServerOptions& o) { o.natnet_server = v; }},
      {"natnet_mapping", "NatNet mapping file: stage markers to layout names, unit",
       [](const std::string& v, const std::string&, ServerOptions& o) { o.natnet_mapping = v; }},
      {"natnet_multicast_group", "NatNet multicast group, e.g. 239.255.42.99 (empty: unicast)",
       [](const std::string& v, const std::string&, ServerOptions& o) {
         o.natnet_multicast_group = v;
       }},
      {"natnet_data_port", "NatNet multicast data port (1511)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.natnet_data_port = parse_port(v, where);
       }},
      {"natnet_source_id", "source id of the NatNet stream (2000)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.natnet_source_id = static_cast<std::uint32_t>(parse_unsigned(v, 1, 0xffffffffu, where));
       }},
      {"natnet_stale_timeout_ms", "ms without a NatNet frame before the server is stale (1000)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.natnet_stale_timeout = std::chrono::milliseconds(parse_unsigned(v, 10, 86400000, where));
       }},
      // NATS.
      {"nats", "NATS server URL to publish on and serve control from (empty: no NATS)",
       [](const std::string& v, const std::string&, ServerOptions& o) { o.nats = v; }},
      {"nats_max_pending_bytes", "bytes waiting to be published on NATS at most (16 MiB)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.nats_max_pending_bytes = parse_unsigned(v, 1, std::uint64_t{1} << 40, where);
       }},
      {"nats_encodings", "encodings published on NATS, of float32,int16,drive (all three)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.nats_encodings.clear();
         std::size_t start = 0;
         while (start <= v.size()) {
           const std::size_t comma = std::min(v.find(',', start), v.size());
           const std::string token = v.substr(start, comma - start);
           const std::optional<v1::VertexEncoding> encoding = wire::nats_encoding_of(token);
           if (!encoding) {
             throw OptionsError(where + ": '" + token + "' is none of float32, int16, drive");
           }
           if (std::find(o.nats_encodings.begin(), o.nats_encodings.end(), *encoding) ==
               o.nats_encodings.end())
             o.nats_encodings.push_back(*encoding);
           start = comma + 1;
         }
       }},
      {"nats_node", "cluster node name, [A-Za-z0-9_-] (empty: a single node; needs nats)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         if (v.size() > 64 ||
             v.find_first_not_of(
                 "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-") !=
                 std::string::npos)
           throw OptionsError(where + ": '" + v + "' is not 1 to 64 of [A-Za-z0-9_-]");
         o.nats_node = v;
       }},
      {"nats_lease_ms", "ms a rig's lease and a node's heartbeat last in a cluster (1500)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         o.nats_lease = std::chrono::milliseconds(parse_unsigned(v, 300, 60000, where));
       }},
      {"log_level", "trace, debug, info, warning, error, critical or off (default info)",
       [](const std::string& v, const std::string& where, ServerOptions& o) {
         static const char* const levels[] = {"trace", "debug",    "info", "warning",
                                              "error", "critical", "off"};
         for (const char* level : levels) {
           if (v == level) {
             o.log_level = v;
             return;
           }
         }
         throw OptionsError(where + ": unknown log level '" + v + "'");
       }},
  };
  return table;
}

}  // namespace

ServerOptions ServerOptions::defaults() {
  ServerOptions options;
  options.worker_threads = std::max(1u, std::thread::hardware_concurrency());
  return options;
}

void apply_config_file(const std::filesystem::path& path, ServerOptions& options) {
  std::ifstream in(path);
  if (!in) throw OptionsError("config file '" + path.string() + "': cannot be read");
  std::string line;
  for (std::size_t line_number = 1; std::getline(in, line); ++line_number) {
    const std::string where_line =
        "config file '" + path.string() + "' line " + std::to_string(line_number);
    if (const std::size_t hash = line.find('#'); hash != std::string::npos) line.erase(hash);
    const auto trim = [](std::string s) {
      const auto first = s.find_first_not_of(" \t\r");
      if (first == std::string::npos) return std::string();
      return s.substr(first, s.find_last_not_of(" \t\r") - first + 1);
    };
    line = trim(line);
    if (line.empty()) continue;
    const std::size_t equals = line.find('=');
    if (equals == std::string::npos) {
      throw OptionsError(where_line + ": expected 'key = value', got '" + line + "'");
    }
    const std::string key = trim(line.substr(0, equals));
    const std::string value = trim(line.substr(equals + 1));
    const std::string where = where_line + " key '" + key + "'";
    bool is_known = false;
    for (const Field& field : fields()) {
      if (key == field.key) {
        field.set(value, where, options);
        is_known = true;
      }
    }
    if (!is_known) throw OptionsError(where_line + ": unknown key '" + key + "'");
  }
}

CommandLine parse_command_line(const std::vector<std::string>& args) {
  po::options_description description("facerelayd options");
  description.add_options()("help", "print this help and exit")(
      "config", po::value<std::string>(), "read 'key = value' options from this file first");
  for (const Field& field : fields()) {
    description.add_options()(flag_of(field.key).c_str(), po::value<std::string>(), field.help);
  }

  po::variables_map values;
  try {
    po::store(po::command_line_parser(args).options(description).run(), values);
  } catch (const po::error& e) {
    throw OptionsError(std::string("command line: ") + e.what());
  }

  CommandLine result;
  result.options = ServerOptions::defaults();
  std::ostringstream usage;
  usage << description;
  result.usage = usage.str();
  result.wants_help = values.count("help") != 0;
  if (values.count("config") != 0) {
    apply_config_file(values["config"].as<std::string>(), result.options);
  }
  for (const Field& field : fields()) {
    const std::string flag = flag_of(field.key);
    if (values.count(flag) != 0) {
      field.set(values[flag].as<std::string>(), "flag --" + flag, result.options);
    }
  }
  if (!result.wants_help) check_options(result.options);
  return result;
}

void check_options(const ServerOptions& options) {
  if (!options.nats_node.empty() && options.nats.empty()) {
    throw OptionsError("nats_node (--nats-node) needs nats (--nats URL), a server with JetStream");
  }
  if (options.live_link_face_port && options.face_kit_directory.empty()) {
    throw OptionsError(
        "live_link_face_port (--live-link-face-port) needs face_kit_directory "
        "(--face-kit-directory DIR, the ICT face kit: the curves drive its model)");
  }
  const std::uint64_t first_device = options.live_link_face_source_id;
  const std::uint64_t past_devices = first_device + options.live_link_face_max_devices;
  if (options.live_link_face_port && !options.natnet_server.empty() &&
      options.natnet_source_id >= first_device && options.natnet_source_id < past_devices) {
    throw OptionsError("natnet_source_id " + std::to_string(options.natnet_source_id) +
                       " is among the Live Link Face devices' source ids " +
                       std::to_string(first_device) + ".." + std::to_string(past_devices - 1) +
                       " (--live-link-face-source-id, --live-link-face-max-devices): choose "
                       "another --natnet-source-id");
  }
}

}  // namespace facerelay::server
