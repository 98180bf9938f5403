#include "server/protobuf_log.h"

#include <mutex>

#include <google/protobuf/stubs/logging.h>
#include <spdlog/spdlog.h>

#include "server/rate_limiter.h"

namespace facerelay::server {

namespace {

namespace pb = google::protobuf;

// The handler is a plain function: its state lives here, for the whole process.
struct ProtobufLogState {
  std::mutex mutex;
  RateLimiter limiter{5, std::chrono::seconds(1)};  // under mutex
  ProtobufLogCounts counts;                         // under mutex
};

ProtobufLogState& state() {
  static ProtobufLogState* const instance = new ProtobufLogState();  // never destroyed:
  return *instance;  // protobuf may log from other threads during exit
}

spdlog::level::level_enum spdlog_level(pb::LogLevel level) {
  switch (level) {
    case pb::LOGLEVEL_INFO:
      return spdlog::level::info;
    case pb::LOGLEVEL_WARNING:
    case pb::LOGLEVEL_ERROR:
      return spdlog::level::warn;
    case pb::LOGLEVEL_FATAL:
      break;
  }
  return spdlog::level::critical;
}

void handle(pb::LogLevel level, const char* filename, int line, const std::string& message) {
  ProtobufLogState& s = state();
  std::uint64_t suppressed = 0;
  {
    std::lock_guard lock(s.mutex);
    ++s.counts.lines;
    const auto now = std::chrono::steady_clock::now().time_since_epoch();
    if (level != pb::LOGLEVEL_FATAL && !s.limiter.allow(now)) {
      ++s.counts.suppressed;
      return;
    }
    suppressed = s.limiter.take_suppressed();
  }
  if (suppressed == 0) {
    spdlog::log(spdlog_level(level), "protobuf ({}:{}): {}", filename, line, message);
  } else {
    spdlog::log(spdlog_level(level), "protobuf ({}:{}): {} ({} more suppressed)", filename, line,
                message, suppressed);
  }
}

}  // namespace

void route_protobuf_log() {
  static std::once_flag once;
  std::call_once(once, [] {
    state();
    pb::SetLogHandler(&handle);
  });
}

ProtobufLogCounts protobuf_log_counts() {
  ProtobufLogState& s = state();
  std::lock_guard lock(s.mutex);
  return s.counts;
}

}  // namespace facerelay::server
