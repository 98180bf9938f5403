#pragma once
// The daemon's configuration: one plain struct with its defaults, read from a
// `key = value` file and from command-line flags (flags win over the file).

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/one_euro_filter.h"
#include "proto/facerelay.pb.h"

namespace facerelay::server {

/// A configuration file or command line that cannot be used: an unknown key or flag, a
/// value that does not parse or is out of range, a file that cannot be read. The message
/// names the key or flag and the offending value.
class OptionsError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// The marker filters ServerOptions::marker_filter names.
enum class MarkerFilter { none, one_euro };

/// Everything `facerelayd` can be configured with. Each field names its config-file key
/// and its command-line flag; a port of 0 asks the OS for an ephemeral port (the daemon
/// reports the one it got).
struct ServerOptions {
  /// Address every socket binds to. Key `bind_address`, flag `--bind-address`.
  /// Default 127.0.0.1 (loopback only; a capture network needs an explicit address).
  std::string bind_address = "127.0.0.1";
  /// UDP port capture sources send `Datagram`s to. Key `udp_port`, flag `--udp-port`.
  /// Default 7400.
  std::uint16_t udp_port = 7400;
  /// TCP port of the length-delimited `Envelope` stream: control, TCP ingest and
  /// subscribers. Key `tcp_port`, flag `--tcp-port`. Default 7401.
  std::uint16_t tcp_port = 7401;
  /// HTTP port of the metrics endpoint. Key `metrics_port`, flag `--metrics-port`.
  /// Default 7402. Serves `GET /metrics` in Prometheus' text format, the WebSocket
  /// transport `GET /ws` and the viewer's files (`viewer_directory`).
  std::uint16_t metrics_port = 7402;
  /// The built viewer (clients/viewer/dist) served on the HTTP port: `GET /` is its
  /// index.html (server/static_files.h: no path out of it, GET and HEAD only). Key
  /// `viewer_directory`, flag `--viewer-directory`. Default: empty, and `/` answers a short
  /// page saying the viewer is not installed.
  std::filesystem::path viewer_directory;
  /// WebSocket connections (`GET /ws` on the HTTP port) open at once, apart from the 16
  /// HTTP connections of scrapes and files; one more is answered 503 (reason
  /// connection_limit). Key `max_websocket_connections`, flag
  /// `--max-websocket-connections`. Default 32.
  std::size_t max_websocket_connections = 32;
  /// Directory of the daemon's state: the rig registry (rig file copies, ids, names,
  /// bindings, calibrations; layout in server/registry_store.h) is saved there and
  /// reloaded on start, and a relative rig path in `register_rig` is resolved against it.
  /// Key `state_directory`, flag `--state-directory`. Default: empty, which persists
  /// nothing (rigs and calibrations are lost on restart; relative rig paths are resolved
  /// against the working directory).
  std::filesystem::path state_directory;
  /// Threads that run the I/O and the rigs. Key `worker_threads`, flag
  /// `--worker-threads`. Default std::thread::hardware_concurrency() (1 if unknown).
  std::size_t worker_threads = 0;
  /// Frames queued per subscriber and subscribed rig; when a rig's share is full, its
  /// oldest frame is dropped (and counted), the other rigs' frames stay. Key
  /// `subscriber_queue_depth`, flag `--subscriber-queue-depth`. Default 8, at least 1.
  std::size_t subscriber_queue_depth = 8;
  /// spdlog level: trace, debug, info, warning, error, critical, off. Key `log_level`,
  /// flag `--log-level`. Default info.
  std::string log_level = "info";

  // Limits on what the network can make the daemon hold (README, "Security"). Every
  // refusal is counted by reason in facerelay_drops_total (bad_input.h).

  /// TCP connections open at once on the envelope port. One more closes the oldest
  /// connection that has not said Hello yet, or, when every one has, is answered with a
  /// Reply (request id 0, RESOURCE_EXHAUSTED) and closed (reason connection_limit). Key
  /// `max_connections`, flag `--max-connections`. Default 256: keep it below the
  /// descriptor limit (`ulimit -n`), which the daemon checks at start.
  std::size_t max_connections = 256;
  /// Largest envelope, bytes, other than a register_rig upload: a longer length prefix
  /// closes the connection (reason message_too_large). Key `max_message_size`, flag
  /// `--max-message-size`. Default 1 MiB.
  std::size_t max_message_size = 1u << 20;
  /// Largest register_rig upload envelope, bytes, accepted only on a connection allowed
  /// to control (see `control_token_file`) whose message starts as an upload. Key
  /// `max_upload_size`, flag `--max-upload-size`. Default 64 MiB.
  std::size_t max_upload_size = 64u << 20;
  /// Bytes of incomplete messages and of requests waiting to be served, summed over
  /// every connection; the connection whose bytes pass it is closed (reason
  /// buffer_budget). Key `max_buffered_bytes`, flag `--max-buffered-bytes`. Default 256 MiB.
  std::size_t max_buffered_bytes = 256u << 20;
  /// Reply bytes queued for one connection (a client that sends requests but does not
  /// read); past it the connection is closed (reason reply_backlog). Key
  /// `max_reply_bytes`, flag `--max-reply-bytes`. Default 16 MiB.
  std::size_t max_reply_bytes = 16u << 20;
  /// A connection must send its Hello within this (reason handshake_timeout). Key
  /// `handshake_timeout_ms`, flag `--handshake-timeout-ms`. Default 5000.
  std::chrono::milliseconds handshake_timeout{5000};
  /// A message whose first byte arrived must be complete within this (reason
  /// message_timeout). Key `message_timeout_ms`, flag `--message-timeout-ms`. Default 30000.
  std::chrono::milliseconds message_timeout{30000};
  /// A connection that is no subscriber, has no request running and sent nothing for
  /// this long is closed (reason idle_timeout). Key `idle_timeout_ms`, flag
  /// `--idle-timeout-ms`. Default 600000 (10 min: a controller may wait long between
  /// requests; connections are capped anyway).
  std::chrono::milliseconds idle_timeout{600000};
  /// A file holding the control token (surrounding whitespace ignored). With it, only a
  /// connection whose Hello carries the token (`Hello.control_token`) may send requests;
  /// without it, only connections from a loopback address may (others: reason
  /// unauthorized, PERMISSION_DENIED). Key `control_token_file`, flag
  /// `--control-token-file`. Default: empty (loopback only).
  std::filesystem::path control_token_file;
  /// The only folder `register_rig` reads a `rig_path` from: the path is resolved against
  /// it, canonicalised (symlinks followed), and must stay inside it. Key `rig_directory`,
  /// flag `--rig-directory`. Default: empty, which refuses every rig_path (upload the
  /// rig instead).
  std::filesystem::path rig_directory;
  /// Largest rig file read from `rig_directory`, bytes (reason rig_path_refused). Key
  /// `max_rig_file_size`, flag `--max-rig-file-size`. Default 256 MiB.
  std::size_t max_rig_file_size = 256u << 20;
  /// A valid marker further than this many times the neutral's radius (the largest
  /// distance of a neutral marker from the neutral's centroid) from the frame's median
  /// marker is implausible: used as invalid, like NaN, and counted (reason
  /// implausible_markers). Key `marker_range_factor`, flag `--marker-range-factor`.
  /// Default 10. Before the actor is calibrated only the absolute bound below applies.
  std::uint32_t marker_range_factor = 10;
  /// A valid marker with a coordinate beyond this many metres (in any unit) is
  /// implausible likewise, calibrated or not. Key `max_marker_coordinate_m`, flag
  /// `--max-marker-coordinate-m`. Default 1000.
  std::uint32_t max_marker_coordinate_m = 1000;
  /// A marker frame whose sequence is further than this from the source's highest is
  /// dropped without moving it, unless the next frame continues it (a restart there):
  /// SequenceTrackerOptions::max_jump (reason sequence_jump). Key `max_sequence_jump`,
  /// flag `--max-sequence-jump`. Default 65536.
  std::uint64_t max_sequence_jump = 65536;
  /// The causal filter every marker source's frames go through before the rigs see them
  /// (server/ingest.h; core/one_euro_filter.h). Key `marker_filter`, flag
  /// `--marker-filter`: `one-euro` or `none`. Default one-euro: with the parameters below
  /// it adds at most one frame of lag at 120 Hz and halves the marker noise
  /// (README "Marker noise: the One Euro filter").
  MarkerFilter marker_filter = MarkerFilter::one_euro;
  /// Its parameters. Keys `marker_filter_min_cutoff_hz` (> 0), `marker_filter_beta` (Hz
  /// per mm/s, >= 0), `marker_filter_d_cutoff_hz` (> 0), flags likewise with '-'.
  /// Defaults OneEuroOptions's.
  OneEuroOptions marker_filter_options;

  // Live Link Face (Epic's iPhone app) over UDP: live_link_face_listener.h, README "Live
  // Link Face". Each device's curves become its actor's virtual markers through the face
  // kit, a marker source like any other.

  /// UDP port the app streams to. Key `live_link_face_port`, flag
  /// `--live-link-face-port`: a port (the app's default is 11111; 0 = ephemeral) or `off`.
  /// Default off. Needs `face_kit_directory`.
  std::optional<std::uint16_t> live_link_face_port;
  /// The ICT face kit folder (generic_neutral_mesh.obj, expressions/): the model the
  /// curves drive. Key `face_kit_directory`, flag `--face-kit-directory`. Default: empty,
  /// required with `live_link_face_port`.
  std::filesystem::path face_kit_directory;
  /// The marker layout on the kit's topology. Key `face_kit_layout`, flag
  /// `--face-kit-layout`. Default: empty, meaning `markers/ict39.json` in the kit.
  std::filesystem::path face_kit_layout;
  /// The actor's identity (#V vertices of the kit). Key `face_kit_actor`, flag
  /// `--face-kit-actor`. Default: empty, meaning `identities/actor.obj` in the kit.
  std::filesystem::path face_kit_actor;
  /// The source id of the first device heard; the next devices get the following ids,
  /// in the order they are first heard. Key `live_link_face_source_id`, flag
  /// `--live-link-face-source-id`. Default 1000.
  std::uint32_t live_link_face_source_id = 1000;
  /// Devices (device ids) kept at once; a datagram of one more is dropped (reason
  /// live_link_face_device_limit) until a stale device is forgotten. Key
  /// `live_link_face_max_devices`, flag `--live-link-face-max-devices`. Default 8.
  std::size_t live_link_face_max_devices = 8;
  /// A device silent this long is marked stale (logged, metrics), and marked live again
  /// on its next datagram; a stale device may be forgotten to make room for a new one.
  /// Key `live_link_face_timeout_ms`, flag `--live-link-face-timeout-ms`. Default 1000.
  std::chrono::milliseconds live_link_face_timeout{1000};
  // OptiTrack NatNet client (natnet_client.h, README "OptiTrack NatNet"). Off unless
  // `natnet_server` is set. Its sockets bind `bind_address`.

  /// The NatNet server (Motive) to read labeled markers from: `HOST` or `HOST:PORT`, an IP
  /// address and its command port (default 1510). Key `natnet_server`, flag
  /// `--natnet-server`. Default: empty, no NatNet client.
  std::string natnet_server;
  /// The mapping file (server/natnet_mapping.h): stage markers to layout names, the
  /// source's unit. Key `natnet_mapping`, flag `--natnet-mapping`. Required with
  /// `natnet_server`.
  std::filesystem::path natnet_mapping;
  /// The multicast group the server streams to (Motive's default 239.255.42.99); empty
  /// for unicast (frames sent to the client's command socket). Key
  /// `natnet_multicast_group`, flag `--natnet-multicast-group`. Default: empty (unicast).
  std::string natnet_multicast_group;
  /// The data port multicast frames arrive on. Key `natnet_data_port`, flag
  /// `--natnet-data-port`. Default 1511.
  std::uint16_t natnet_data_port = 1511;
  /// The source id of the NatNet stream (what rigs are bound to). Key `natnet_source_id`,
  /// flag `--natnet-source-id`. Default 2000 (after the Live Link Face devices' 1000 on).
  std::uint32_t natnet_source_id = 2000;
  /// A server that sent no frame for this long is marked stale and connected again. Key
  /// `natnet_stale_timeout_ms`, flag `--natnet-stale-timeout-ms`. Default 1000.
  std::chrono::milliseconds natnet_stale_timeout{1000};

  // NATS (nats_bus.h, README "NATS"). Off unless `nats` is set.

  /// The NATS server to publish frames to and serve control requests from, a libnats URL
  /// (`nats://127.0.0.1:4222`, several comma-separated). The daemon refuses to start when
  /// none can be reached; once connected, libnats reconnects for ever. Key `nats`, flag
  /// `--nats`. Default: empty, no NATS.
  std::string nats;
  /// Bytes of messages waiting to be published at most; a message that would pass it is
  /// dropped (reason nats_backlog). Key `nats_max_pending_bytes`, flag
  /// `--nats-max-pending-bytes`. Default 16 MiB.
  std::size_t nats_max_pending_bytes = 16u << 20;
  /// The encodings every rig's frames are published in, each on its own subject: a
  /// comma-separated list of float32, int16 and drive. Key `nats_encodings`, flag
  /// `--nats-encodings`. Default all three.
  std::vector<v1::VertexEncoding> nats_encodings = {
      v1::VERTEX_ENCODING_FLOAT32, v1::VERTEX_ENCODING_DELTA_INT16, v1::VERTEX_ENCODING_DRIVE};

  /// Cluster mode (cluster_node.h, README "Several nodes"): this node's name, unique in
  /// the cluster, of [A-Za-z0-9_-] (at most 64). Needs `nats`, and a NATS server with
  /// JetStream. Key `nats_node`, flag `--nats-node`. Default: empty, a single node.
  std::string nats_node;
  /// The lease of a rig and a node's heartbeat, ms: renewed every third of it; a node not
  /// heard of for this long is gone, and its rigs are taken over. Key `nats_lease_ms`,
  /// flag `--nats-lease-ms`, in [300, 60000]. Default 1500.
  std::chrono::milliseconds nats_lease{1500};

  /// The defaults above, with `worker_threads` resolved to the hardware's.
  static ServerOptions defaults();
};

/// What the command line asked for.
struct CommandLine {
  ServerOptions options;
  /// True for `--help`: print `usage` and exit.
  bool wants_help = false;
  std::string usage;
};

/// Parses `key = value` lines (`#` starts a comment, blank lines are skipped) over
/// `options`, keys as documented in `ServerOptions`.
/// \throw OptionsError naming the file, the line and the key for an unknown key, a
/// malformed line or a bad value; naming the file when it cannot be read.
void apply_config_file(const std::filesystem::path& path, ServerOptions& options);

/// Parses the command line: `--config FILE` (read first), then every flag of
/// `ServerOptions`, which overrides the file; `--help`. `args` excludes the program name.
/// \throw OptionsError naming the flag for an unknown flag or a bad value, or options
///        that do not go together (check_options()).
CommandLine parse_command_line(const std::vector<std::string>& args);

/// Checks options that depend on each other: `live_link_face_port` needs
/// `face_kit_directory`.
/// \throw OptionsError naming both.
void check_options(const ServerOptions& options);

}  // namespace facerelay::server
