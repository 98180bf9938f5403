// facerelayd: the daemon. Parses its options, starts the server and runs it until
// SIGINT or SIGTERM. Startup errors are caught here, once.

#include <cstdio>
#include <exception>
#include <memory>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

#include "server/core_remap_stage.h"
#include "server/daemon.h"
#include "server/options.h"

int main(int argc, char* argv[]) {
  try {
    const facerelay::server::CommandLine command_line =
        facerelay::server::parse_command_line(std::vector<std::string>(argv + 1, argv + argc));
    if (command_line.wants_help) {
      std::printf("usage: facerelayd [options]\n%s", command_line.usage.c_str());
      return 0;
    }
    const facerelay::server::ServerOptions& options = command_line.options;
    spdlog::set_level(spdlog::level::from_str(options.log_level));
    facerelay::server::Server server(options, facerelay::server::core_remap_stage_factory());
    server.run();
    return 0;
  } catch (const facerelay::server::OptionsError& e) {
    std::fprintf(stderr, "facerelayd: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "facerelayd: %s\n", e.what());
    return 1;
  }
}
