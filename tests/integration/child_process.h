#pragma once
// Child processes for the integration tests: spawned with stdout and stderr in files,
// killed when destroyed, waited for with bounds (the same helpers replay_test.cpp holds),
// shared by live_link_face_test.cpp and natnet_test.cpp.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <memory>
#include <optional>
#include <regex>
#include <string>
#include <thread>
#include <vector>
#include "tests/eventually.h"

extern char** environ;

namespace facerelay::test {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

inline std::string slurp(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// A child process, its stdout and stderr in files; killed when destroyed.
class Child {
 public:
  Child(const std::vector<std::string>& argv, const fs::path& out, const fs::path& err)
      : out_(out), err_(err), command_(argv.empty() ? "" : fs::path(argv[0]).filename().string()) {
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_addopen(&actions, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    const int rc = ::posix_spawn(&pid_, args[0], &actions, nullptr, args.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) {
      pid_ = -1;
      ADD_FAILURE() << "cannot spawn " << argv[0] << ": " << std::strerror(rc);
    }
  }
  ~Child() { kill(); }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  pid_t pid() const { return pid_; }
  bool is_running() const { return pid_ > 0 && !status_; }

  /// The exit status once the child ended within `timeout` (128 + signal when killed).
  std::optional<int> wait_for(std::chrono::milliseconds timeout) {
    const Clock::time_point deadline = Clock::now() + timeout;
    while (is_running()) {
      int raw = 0;
      const pid_t r = ::waitpid(pid_, &raw, WNOHANG);
      if (r == pid_) {
        status_ = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
        break;
      }
      if (Clock::now() >= deadline) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return status_;
  }

  /// Sends `signal`.
  void signal(int signal) {
    if (is_running()) ::kill(pid_, signal);
  }

  /// SIGKILL and reap.
  void kill() {
    if (!is_running()) return;
    ::kill(pid_, SIGKILL);
    int raw = 0;
    ::waitpid(pid_, &raw, 0);
    status_ = 128 + SIGKILL;
  }

  /// Waits until stdout holds a match of `pattern` and returns it, or nothing within
  /// `timeout` (or when the child ended without printing it).
  std::optional<std::smatch> await_output(const std::regex& pattern,
                                          std::chrono::milliseconds timeout) {
    const Clock::time_point deadline = Clock::now() + timeout;
    for (;;) {
      output_ = slurp(out_);
      std::smatch match;
      if (std::regex_search(output_, match, pattern)) return match;
      if (Clock::now() >= deadline || wait_for(std::chrono::milliseconds(0))) return std::nullopt;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  }

  std::string out() const { return slurp(out_); }
  std::string err() const { return slurp(err_); }
  /// For failure messages.
  std::string describe() const { return command_ + " stdout:\n" + out() + "\nstderr:\n" + err(); }

 private:
  fs::path out_, err_;
  std::string command_;
  pid_t pid_ = -1;
  std::optional<int> status_;
  std::string output_;
};

/// Runs a tool to completion (bounded); returns its exit status, -1 on timeout.
inline int run_tool(const std::vector<std::string>& argv, const fs::path& dir,
                    const std::string& name,
                    std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
  Child child(argv, dir / (name + ".out"), dir / (name + ".err"));
  const std::optional<int> status = child.wait_for(timeout);
  if (!status || *status != 0) std::cerr << child.describe() << "\n";
  return status.value_or(-1);
}

/// Starts `argv` with its output in `dir`/`name`.out and .err, kept in `children` (each
/// killed when the list is cleared).
inline Child& spawn_child(std::vector<std::unique_ptr<Child>>& children, const fs::path& dir,
                          const std::vector<std::string>& argv, const std::string& name) {
  children.push_back(std::make_unique<Child>(argv, dir / (name + ".out"), dir / (name + ".err")));
  return *children.back();
}

/// SIGINT to a running daemon, as an operator's Ctrl-C: it must stop cleanly (exit 0)
/// within 10 s.
/// The integration tests' facerelayd command line: `exe` on ephemeral loopback ports, two
/// workers, a 32-frame subscriber queue, rig files read from `rig_directory`, logging at
/// `log_level`, then `extra`.
inline std::vector<std::string> daemon_command(const std::string& exe,
                                               const fs::path& rig_directory,
                                               const std::string& log_level,
                                               const std::vector<std::string>& extra) {
  std::vector<std::string> argv = {exe,
                                   "--worker-threads",
                                   "2",
                                   "--subscriber-queue-depth",
                                   "32",
                                   "--log-level",
                                   log_level,
                                   "--udp-port",
                                   "0",
                                   "--tcp-port",
                                   "0",
                                   "--metrics-port",
                                   "0",
                                   "--rig-directory",
                                   rig_directory.string()};
  argv.insert(argv.end(), extra.begin(), extra.end());
  return argv;
}

inline void stop_daemon_cleanly(std::unique_ptr<Child>& daemon) {
  if (daemon && daemon->is_running()) {
    daemon->signal(SIGINT);
    const std::optional<int> status = daemon->wait_for(std::chrono::seconds(10));
    EXPECT_EQ(status, std::optional<int>(0)) << "facerelayd did not stop cleanly on SIGINT\n"
                                             << daemon->describe();
  }
  daemon.reset();
}

}  // namespace facerelay::test
