#pragma once
// The daemon's configuration: one plain struct with its defaults, read from a
// `key = value` file and from command-line flags (flags win over the file).

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace facerelay::server {

/// A configuration file or command line that cannot be used: an unknown key or flag, a
/// value that does not parse or is out of range, a file that cannot be read. The message
/// names the key or flag and the offending value.
class OptionsError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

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
  /// Default 7402. Serves `GET /metrics` in Prometheus' text format.
  std::uint16_t metrics_port = 7402;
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
  /// Frames queued per subscriber; when full, the oldest is dropped (and counted). Key
  /// `subscriber_queue_depth`, flag `--subscriber-queue-depth`. Default 8, at least 1.
  std::size_t subscriber_queue_depth = 8;
  /// spdlog level: trace, debug, info, warning, error, critical, off. Key `log_level`,
  /// flag `--log-level`. Default info.
  std::string log_level = "info";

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
/// \throw OptionsError naming the flag for an unknown flag or a bad value.
CommandLine parse_command_line(const std::vector<std::string>& args);

}  // namespace facerelay::server
