// facerelayd: the daemon. Parses its options, starts the server and runs it until
// SIGINT or SIGTERM. Startup errors are caught here, once.
//
// Once every socket is bound and the daemon is serving, it prints exactly one line to
// stdout, and flushes it, naming the ports it actually bound (the ephemeral ones when a
// port of 0 was asked for):
//
//   facerelayd listening udp=<port> tcp=<port> metrics=<port>
//
// followed by ` live_link_face=<port>` when the Live Link Face port is on.
// Scripts and the integration tests read the ports from that line; keep its form. All
// logging goes to stderr (spdlog's default sink is stdout, so main moves it to stderr),
// so stdout carries nothing but that line. protobuf's own log lines (a string field of a
// peer's message that is not UTF-8) go through spdlog too, at a rate limit (protobuf_log.h).

#include <cstdio>
#include <exception>
#include <memory>
#include <string>
#include <vector>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "server/core_remap_stage.h"
#include "server/daemon.h"
#include "server/options.h"
#include "server/protobuf_log.h"

int main(int argc, char* argv[]) {
  try {
    spdlog::set_default_logger(spdlog::stderr_color_mt("facerelayd"));
    facerelay::server::route_protobuf_log();
    const facerelay::server::CommandLine command_line =
        facerelay::server::parse_command_line(std::vector<std::string>(argv + 1, argv + argc));
    if (command_line.wants_help) {
      std::printf(
          "usage: facerelayd [options]\n%s\n"
          "Once serving, prints one line to stdout with the ports it bound:\n"
          "  facerelayd listening udp=<port> tcp=<port> metrics=<port>"
          " [live_link_face=<port>]\n",
          command_line.usage.c_str());
      return 0;
    }
    const facerelay::server::ServerOptions& options = command_line.options;
    spdlog::set_level(spdlog::level::from_str(options.log_level));
    facerelay::server::Server server(options, facerelay::server::core_remap_stage_factory(),
                                     facerelay::server::core_rig_file_check);
    server.run([&server] {
      std::printf(
          "facerelayd listening udp=%u tcp=%u metrics=%u", static_cast<unsigned>(server.udp_port()),
          static_cast<unsigned>(server.tcp_port()), static_cast<unsigned>(server.metrics_port()));
      if (server.live_link_face_port() != 0)
        std::printf(" live_link_face=%u", static_cast<unsigned>(server.live_link_face_port()));
      std::printf("\n");
      std::fflush(stdout);
    });
    return 0;
  } catch (const facerelay::server::OptionsError& e) {
    std::fprintf(stderr, "facerelayd: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "facerelayd: %s\n", e.what());
    return 1;
  }
}
