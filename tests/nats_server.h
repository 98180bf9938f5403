#pragma once
// Debian's nats-server for the NATS tests: started by the test on 127.0.0.1 with an
// ephemeral port (`-p -1`: the server picks a free one and writes it to a ports file,
// `--ports_file_dir`), stopped (SIGTERM, then SIGKILL) when destroyed. FACERELAY_NATS_SERVER
// is the program CMake found, empty when nats-server is not installed: the tests then skip
// with that reason (scripts/setup.sh installs it, so CI runs them).

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace facerelay::test {

class NatsServer {
 public:
  /// Whether nats-server is installed; otherwise `missing_reason()` says why not.
  static bool is_installed() { return !std::string(FACERELAY_NATS_SERVER).empty(); }
  static std::string missing_reason() {
    return "nats-server is not installed (Debian package nats-server; scripts/setup.sh "
           "installs it)";
  }

  /// Starts nats-server with its ports file, log and optional `config` text (a
  /// nats-server configuration, e.g. "max_payload: 1000") in `dir`. url() is empty when
  /// it did not start within 10 s (error() says why).
  /// `port` 0 lets the server pick one (-p -1); another port restarts a stopped server on
  /// the same address.
  /// `jetstream`: with JetStream (-js), its storage in `dir`/jetstream (the cluster's
  /// key-value buckets, README "Several nodes").
  NatsServer(const std::filesystem::path& dir, const std::string& config = {}, int port = 0,
             bool jetstream = false)
      : dir_(dir) {
    std::filesystem::create_directories(dir_);
    const std::string port_flag = port == 0 ? "-1" : std::to_string(port);
    std::vector<std::string> argv = {FACERELAY_NATS_SERVER,
                                     "-a",
                                     "127.0.0.1",
                                     "-p",
                                     port_flag,
                                     "--ports_file_dir",
                                     dir_.string(),
                                     "-l",
                                     (dir_ / "nats-server.log").string()};
    if (jetstream) argv.insert(argv.end(), {"-js", "-sd", (dir_ / "jetstream").string()});
    if (!config.empty()) {
      const std::filesystem::path file = dir_ / "nats-server.conf";
      std::ofstream(file) << config << "\n";
      argv.insert(argv.end(), {"-c", file.string()});
    }
    std::vector<char*> args;
    for (std::string& a : argv) args.push_back(a.data());
    args.push_back(nullptr);
    const int rc = ::posix_spawn(&pid_, args[0], nullptr, nullptr, args.data(), environ);
    if (rc != 0) {
      pid_ = -1;
      error_ = std::string("cannot spawn nats-server: ") + std::strerror(rc);
      return;
    }
    // The ports file: {"nats":["nats://127.0.0.1:PORT"]}.
    const std::filesystem::path ports = dir_ / ("nats-server_" + std::to_string(pid_) + ".ports");
    const std::regex url(R"((nats://127\.0\.0\.1:\d+))");
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (std::chrono::steady_clock::now() < deadline) {
      std::ifstream in(ports);
      const std::string text{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
      std::smatch m;
      if (std::regex_search(text, m, url)) {
        url_ = m[1];
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    error_ = "nats-server wrote no ports file " + ports.string() + " within 10 s";
  }
  ~NatsServer() { stop(); }
  NatsServer(const NatsServer&) = delete;
  NatsServer& operator=(const NatsServer&) = delete;

  /// nats://127.0.0.1:PORT, empty when it did not start.
  const std::string& url() const { return url_; }
  const std::string& error() const { return error_; }

  /// SIGTERM, SIGKILL after 5 s; reaped. Idempotent.
  void stop() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    int status = 0;
    while (::waitpid(pid_, &status, WNOHANG) == 0) {
      if (std::chrono::steady_clock::now() >= deadline) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    pid_ = -1;
  }

 private:
  std::filesystem::path dir_;
  pid_t pid_ = -1;
  std::string url_;
  std::string error_;
};

}  // namespace facerelay::test
