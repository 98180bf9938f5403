#include "server/remote_source.h"

#include <charconv>
#include <chrono>
#include <string>
#include <utility>

namespace facerelay::server {

namespace {

constexpr std::string_view kPrefix = "facerelay.v1.source.";
constexpr std::string_view kSuffix = ".markers";
constexpr auto kPoll = std::chrono::milliseconds(100);
// A source that came in here this recently is this node's.
constexpr auto kLocalFor = std::chrono::seconds(2);
// Local sources remembered at most; beyond, the oldest are forgotten.
constexpr std::size_t kMaxLocalSources = 4096;

}  // namespace

std::optional<std::uint32_t> markers_subject_source(std::string_view subject) {
  if (subject.size() <= kPrefix.size() + kSuffix.size() || !subject.starts_with(kPrefix) ||
      !subject.ends_with(kSuffix))
    return std::nullopt;
  const std::string_view digits =
      subject.substr(kPrefix.size(), subject.size() - kPrefix.size() - kSuffix.size());
  std::uint32_t id = 0;
  const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), id);
  if (ec != std::errc() || end != digits.data() + digits.size()) return std::nullopt;
  return id;
}

RemoteSources::RemoteSources(NatsConnection& connection, RemoteSourceSinks sinks,
                             BadInputCounters& bad_input, int max_pending_messages)
    : sinks_(std::move(sinks)),
      bad_input_(bad_input),
      subscription_(connection.subscribe(std::string(kPrefix) + "*" + std::string(kSuffix),
                                         max_pending_messages)),
      thread_([this] { run(); }) {}

RemoteSources::~RemoteSources() {
  is_stopping_.store(true);
  thread_.join();
}

void RemoteSources::set_wanted(std::set<std::uint32_t> source_ids) {
  std::lock_guard lock(mutex_);
  wanted_ = std::move(source_ids);
}

void RemoteSources::note_local(std::uint32_t source_id) {
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard lock(mutex_);
  if (local_.size() >= kMaxLocalSources && local_.count(source_id) == 0) {
    std::erase_if(local_, [&](const auto& entry) { return now - entry.second > kLocalFor; });
    if (local_.size() >= kMaxLocalSources) local_.clear();
  }
  local_[source_id] = now;
}

std::set<std::uint32_t> RemoteSources::wanted() const {
  std::lock_guard lock(mutex_);
  return wanted_;
}

void RemoteSources::run() {
  while (!is_stopping_.load()) {
    const NatsMessage message = subscription_.next(kPoll);
    const std::int64_t dropped = subscription_.dropped();
    if (dropped > dropped_seen_) {
      for (std::int64_t i = dropped_seen_; i < dropped; ++i) {
        bad_input_.report(BadInput::kRemoteSourceDropped,
                          "NATS: a remote source's marker message dropped (" +
                              std::to_string(dropped) +
                              " so far): this node does not keep up with the sources");
      }
      dropped_seen_ = dropped;
    }
    if (message) handle(message);
  }
}

void RemoteSources::handle(const NatsMessage& message) {
  const std::optional<std::uint32_t> source = markers_subject_source(message.subject());
  if (!source) return;
  {
    std::lock_guard lock(mutex_);
    const auto local = local_.find(*source);
    if (local != local_.end() && std::chrono::steady_clock::now() - local->second < kLocalFor) {
      bad_input_.report(BadInput::kSourceIdConflict,
                        "NATS: source " + std::to_string(*source) +
                            " comes in at this node and at another; its messages from the "
                            "other are dropped (give each source its own id)");
      return;
    }
    if (wanted_.count(*source) == 0) return;
  }
  const std::string_view data = message.data();
  v1::Envelope envelope;
  if (!envelope.ParseFromArray(data.data(), static_cast<int>(data.size()))) {
    return bad_input_.report(BadInput::kMalformedEnvelope,
                             "NATS: a message of " + std::to_string(data.size()) + " bytes on " +
                                 std::string(message.subject()) + " that is no Envelope");
  }
  // The subject's source is the one that counts: a message naming another is refused.
  if (envelope.has_stream_description() && envelope.stream_description().source_id() == *source) {
    messages_.fetch_add(1, std::memory_order_relaxed);
    sinks_.description(envelope.stream_description());
  } else if (envelope.has_marker_frame() && envelope.marker_frame().source_id() == *source) {
    messages_.fetch_add(1, std::memory_order_relaxed);
    sinks_.frame(envelope.marker_frame());
  } else {
    bad_input_.report(BadInput::kMalformedEnvelope,
                      "NATS: a message on " + std::string(message.subject()) +
                          " that is no stream description or marker frame of that source");
  }
}

}  // namespace facerelay::server
