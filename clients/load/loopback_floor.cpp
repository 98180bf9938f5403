#include "clients/load/loopback_floor.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <deque>
#include <exception>
#include <memory>
#include <string>
#include <string_view>
#include <system_error>
#include <thread>

#include "clients/lib/errors.h"
#include "proto/wire/framing.h"
#include "proto/wire/vertex_encoding.h"

namespace facerelay::load {

namespace {

[[noreturn]] void throw_errno(const std::string& what) {
  throw std::system_error(errno, std::generic_category(), "loopback_floor: " + what);
}

/// A file descriptor closed when it goes out of scope.
class Socket {
 public:
  explicit Socket(int fd = -1) : fd_(fd) {}
  Socket(Socket&& other) noexcept : fd_(other.fd_) { other.fd_ = -1; }
  Socket& operator=(Socket&& other) noexcept {
    std::swap(fd_, other.fd_);
    return *this;
  }
  ~Socket() {
    if (fd_ >= 0) ::close(fd_);
  }
  int fd() const { return fd_; }

 private:
  int fd_;
};

int milliseconds_left(Clock::time_point deadline) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
  return left.count() > 0 ? static_cast<int>(left.count()) : 0;
}

/// Waits for `events` on `fd` until `deadline`. \throw client::TimeoutError on timeout.
void wait_for(int fd, short events, Clock::time_point deadline, const char* what) {
  for (;;) {
    pollfd p{fd, events, 0};
    const int n = ::poll(&p, 1, milliseconds_left(deadline));
    if (n > 0) return;
    if (n == 0) throw client::TimeoutError(std::string("loopback_floor: timed out ") + what);
    if (errno != EINTR) throw_errno("poll");
  }
}

/// A non-blocking listening socket on 127.0.0.1, ephemeral port.
Socket listen_loopback(std::uint16_t& port) {
  Socket s(::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0));
  if (s.fd() < 0) throw_errno("socket");
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  if (::bind(s.fd(), reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0)
    throw_errno("bind 127.0.0.1:0");
  if (::listen(s.fd(), 64) != 0) throw_errno("listen");
  socklen_t size = sizeof address;
  if (::getsockname(s.fd(), reinterpret_cast<sockaddr*>(&address), &size) != 0)
    throw_errno("getsockname");
  port = ntohs(address.sin_port);
  return s;
}

void write_all(int fd, std::string_view bytes, Clock::time_point deadline) {
  while (!bytes.empty()) {
    const ssize_t n = ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
    if (n > 0) {
      bytes.remove_prefix(static_cast<std::size_t>(n));
    } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      wait_for(fd, POLLOUT, deadline, "writing the handshake");
    } else if (n < 0 && errno != EINTR) {
      throw_errno("send");
    }
  }
}

void read_envelope(int fd, wire::DelimitedDecoder& decoder, v1::Envelope& out,
                   Clock::time_point deadline) {
  char buffer[4096];
  for (;;) {
    const wire::DecodeResult r = decoder.next();
    if (r.status == wire::DecodeStatus::kMessage) {
      if (!out.ParseFromArray(r.message.data(), static_cast<int>(r.message.size())))
        throw client::ProtocolError(
            "loopback_floor: a receiver sent a message that is no Envelope");
      return;
    }
    if (r.status == wire::DecodeStatus::kFailed)
      throw client::ProtocolError("loopback_floor: " + decoder.error());
    const ssize_t n = ::recv(fd, buffer, sizeof buffer, 0);
    if (n > 0) {
      decoder.append(std::string_view(buffer, static_cast<std::size_t>(n)));
    } else if (n == 0) {
      throw client::ConnectionError("loopback_floor: a receiver closed during the handshake");
    } else if (errno == EAGAIN || errno == EWOULDBLOCK) {
      wait_for(fd, POLLIN, deadline, "reading the handshake");
    } else if (errno != EINTR) {
      throw_errno("recv");
    }
  }
}

/// The daemon's side of a subscriber's start: Hello → Welcome, subscribe → its reply
/// (with the rest poses for delta-int16, as the daemon sends them).
void handshake(int fd, std::span<const FloorFrame> frames, Clock::time_point deadline) {
  wire::DelimitedDecoder decoder;
  v1::Envelope in, out;
  std::string bytes;
  read_envelope(fd, decoder, in, deadline);
  if (!in.has_hello()) throw client::ProtocolError("loopback_floor: a receiver did not say Hello");
  out.mutable_welcome()->set_protocol_version(wire::kProtocolVersion);
  out.mutable_welcome()->set_server_name("facerelay-load floor");
  out.mutable_welcome()->set_max_message_size(
      static_cast<std::uint32_t>(wire::kDefaultMaxMessageSize));
  wire::append_delimited(out, bytes);
  write_all(fd, bytes, deadline);
  read_envelope(fd, decoder, in, deadline);
  if (!in.has_request() || !in.request().has_subscribe())
    throw client::ProtocolError("loopback_floor: a receiver's first request is no subscribe");
  out.Clear();
  v1::Reply& reply = *out.mutable_reply();
  reply.set_request_id(in.request().request_id());
  reply.set_status(v1::STATUS_CODE_OK);
  v1::SubscribeResult& result = *reply.mutable_subscribe();
  if (in.request().subscribe().encoding() == v1::VERTEX_ENCODING_DELTA_INT16) {
    for (const FloorFrame& f : frames) {
      v1::RigRestPose& rest = *result.add_rest_poses();
      rest.set_rig_id(f.frame.rig_id());
      rest.set_vertex_count(f.frame.vertex_count());
      std::string& positions = *rest.mutable_positions();
      positions.resize(wire::float32_payload_size(f.rest.size() / 3));
      wire::encode_float32(f.rest,
                           std::as_writable_bytes(std::span(positions.data(), positions.size())));
    }
  }
  bytes.clear();
  wire::append_delimited(out, bytes);
  write_all(fd, bytes, deadline);
}

/// Bytes queued for one connection: a serialized frame and how much of it is written.
struct Pending {
  std::shared_ptr<std::string> bytes;
  std::size_t offset = 0;
};

struct Connection {
  Socket socket;
  std::deque<Pending> queue;
};

/// Serialized frames of one rig, reused once no connection holds them any more (a new
/// 300 kB buffer per frame would be an mmap and its page faults every time).
class BufferPool {
 public:
  std::shared_ptr<std::string> acquire() {
    for (const std::shared_ptr<std::string>& b : buffers_) {
      if (b.use_count() == 1) return b;
    }
    buffers_.push_back(std::make_shared<std::string>());
    return buffers_.back();
  }

 private:
  std::vector<std::shared_ptr<std::string>> buffers_;
};

/// Writes what `c` has queued until the socket would block.
/// \throw std::system_error when the receiver has gone.
void write_queued(Connection& c) {
  while (!c.queue.empty()) {
    Pending& p = c.queue.front();
    const ssize_t n = ::send(c.socket.fd(), p.bytes->data() + p.offset, p.bytes->size() - p.offset,
                             MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      p.offset += static_cast<std::size_t>(n);
      if (p.offset == p.bytes->size()) c.queue.pop_front();
    } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      return;
    } else if (n < 0 && errno != EINTR) {
      throw_errno("send");
    }
  }
}

timespec to_timespec(Clock::duration d) {
  const auto ns =
      std::max<std::int64_t>(0, std::chrono::duration_cast<std::chrono::nanoseconds>(d).count());
  return {static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)};
}

/// The sender: ticks paced on the monotonic clock with absolute deadlines (or as fast as
/// the connections take the bytes) until the window's end, then the queues drained.
void send_frames(std::vector<Connection>& connections, std::span<const FloorFrame> frames,
                 const FloorOptions& options, const RunWindow& window, RunTally& tally) {
  const std::size_t rigs = frames.size();
  std::vector<v1::Envelope> envelopes(rigs);
  for (std::size_t r = 0; r < rigs; ++r) *envelopes[r].mutable_vertex_frame() = frames[r].frame;
  std::vector<BufferPool> pools(rigs);
  const bool is_paced = !options.is_as_fast_as_possible;
  const auto period = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / options.rate_hz));
  // Paced: a connection a second behind drops its oldest frame (the daemon drops sooner).
  const std::size_t max_queued =
      is_paced
          ? rigs * std::max<std::size_t>(2, static_cast<std::size_t>(std::ceil(options.rate_hz)))
          : 2 * rigs;
  std::uint64_t tick = 0;
  Clock::time_point due = window.start;
  double late_sum_ms = 0.0;
  std::uint64_t late_count = 0;
  bool is_producing = true;
  std::vector<pollfd> fds;
  std::vector<std::size_t> polled;
  for (;;) {
    if (options.interrupted->load(std::memory_order_relaxed)) is_producing = false;
    Clock::time_point now = Clock::now();
    if (is_producing && now >= window.count_until) is_producing = false;
    bool is_ready = false;
    if (is_producing) {
      if (is_paced) {
        is_ready = now >= due;
      } else {
        is_ready = true;
        for (const Connection& c : connections) is_ready = is_ready && c.queue.size() <= rigs;
      }
    }
    if (is_ready) {
      const std::uint64_t stamp = client::realtime_ns();
      const bool is_counted = stamp >= window.count_from_ns && stamp < window.count_until_ns;
      if (is_paced && is_counted) {
        const double late_ms = std::chrono::duration<double, std::milli>(now - due).count();
        late_sum_ms += late_ms;
        tally.max_late_ms = std::max(tally.max_late_ms, late_ms);
        ++late_count;
      }
      ++tick;
      for (std::size_t r = 0; r < rigs; ++r) {
        v1::VertexFrame& f = *envelopes[r].mutable_vertex_frame();
        f.set_sequence(tick);
        f.set_source_sequence(tick);
        f.set_capture_time_ns(stamp);
        f.set_publish_time_ns(client::realtime_ns());
        std::shared_ptr<std::string> bytes = pools[r].acquire();
        bytes->clear();
        wire::append_delimited(envelopes[r], *bytes);
        for (Connection& c : connections) {
          if (c.queue.size() >= max_queued) {
            // Drop the oldest frame not yet begun, as a daemon's full queue would.
            const auto oldest = c.queue.front().offset > 0 ? c.queue.begin() + 1 : c.queue.begin();
            c.queue.erase(oldest);
            ++tally.sender_drops;
          }
          c.queue.push_back({bytes, 0});
        }
      }
      if (is_counted) ++tally.ticks;
      due = window.start + static_cast<std::int64_t>(tick) * period;
      for (Connection& c : connections) write_queued(c);
      continue;
    }
    fds.clear();
    polled.clear();
    for (std::size_t i = 0; i < connections.size(); ++i) {
      if (connections[i].queue.empty()) continue;
      fds.push_back({connections[i].socket.fd(), POLLOUT, 0});
      polled.push_back(i);
    }
    if (fds.empty()) {
      if (!is_producing) break;
      if (is_paced) {
        const timespec t = to_timespec(std::min(due, window.count_until) - Clock::now());
        ::nanosleep(&t, nullptr);
      }
      continue;
    }
    now = Clock::now();
    const timespec timeout =
        to_timespec(is_paced && is_producing ? due - now : std::chrono::milliseconds(100));
    const int n = ::ppoll(fds.data(), fds.size(), &timeout, nullptr);
    if (n < 0 && errno != EINTR) throw_errno("ppoll");
    for (std::size_t k = 0; n > 0 && k < fds.size(); ++k) {
      if (fds[k].revents & (POLLERR | POLLHUP | POLLNVAL))
        throw client::ConnectionError("loopback_floor: a receiver's connection failed");
      if (fds[k].revents & POLLOUT) write_queued(connections[polled[k]]);
    }
  }
  tally.mean_late_ms = late_count > 0 ? late_sum_ms / static_cast<double>(late_count) : 0.0;
}

/// A receiver thread: a client::Client subscribed to every rig of the floor.
struct Receiver {
  std::thread thread;
  std::vector<RigTally> tallies;
  std::exception_ptr error;
};

}  // namespace

RunTally loopback_floor(std::span<const FloorFrame> frames, const FloorOptions& options) {
  std::uint16_t port = 0;
  const Socket listener = listen_loopback(port);
  std::vector<std::uint32_t> rig_ids;
  for (const FloorFrame& f : frames) rig_ids.push_back(f.frame.rig_id());

  std::atomic<bool> go{false}, stop{false};
  std::atomic<std::size_t> subscribed{0};
  RunWindow window;
  std::vector<Receiver> receivers(options.connections);
  // Threads are stopped and joined on every way out, errors included.
  struct Joiner {
    std::vector<Receiver>& receivers;
    std::atomic<bool>& go;
    std::atomic<bool>& stop;
    ~Joiner() {
      stop.store(true, std::memory_order_release);
      go.store(true, std::memory_order_release);
      for (Receiver& r : receivers) {
        if (r.thread.joinable()) r.thread.join();
      }
    }
  } joiner{receivers, go, stop};
  for (std::size_t i = 0; i < receivers.size(); ++i) {
    receivers[i].thread = std::thread([&, i] {
      Receiver& self = receivers[i];
      try {
        client::ConnectOptions connect;
        connect.port = port;
        connect.client_name = "facerelay-load floor " + std::to_string(i + 1);
        client::Client subscriber(connect);
        subscriber.subscribe(rig_ids, options.encoding);
        ++subscribed;
        while (!go.load(std::memory_order_acquire))
          std::this_thread::sleep_for(std::chrono::milliseconds(1));
        ReceiveOptions receive;
        receive.rig_ids = rig_ids;
        receive.count_from_ns = window.count_from_ns;
        receive.count_until_ns = window.count_until_ns;
        receive.stop = &stop;
        self.tallies = receive_frames(subscriber, receive);
      } catch (...) {
        self.error = std::current_exception();
      }
    });
  }

  std::vector<Connection> connections;
  const Clock::time_point deadline = Clock::now() + std::chrono::seconds(10);
  while (connections.size() < options.connections) {
    wait_for(listener.fd(), POLLIN, deadline, "waiting for the receivers to connect");
    Socket s(::accept4(listener.fd(), nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC));
    if (s.fd() < 0) {
      if (errno == EAGAIN || errno == EINTR || errno == ECONNABORTED) continue;
      throw_errno("accept");
    }
    const int one = 1;
    ::setsockopt(s.fd(), IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    handshake(s.fd(), frames, deadline);
    connections.push_back({std::move(s), {}});
  }
  while (subscribed.load() < options.connections) {
    for (const Receiver& r : receivers) {
      if (r.error) std::rethrow_exception(r.error);
    }
    if (Clock::now() > deadline)
      throw client::TimeoutError("loopback_floor: the receivers did not subscribe within 10 s");
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }

  window = RunWindow::starting_now(options.warmup_s, options.duration_s);
  go.store(true, std::memory_order_release);
  RunTally tally;
  tally.seconds = window.seconds();
  std::exception_ptr sender_error;
  std::thread sender([&] {
    try {
      send_frames(connections, frames, options, window, tally);
    } catch (...) {
      sender_error = std::current_exception();
    }
  });
  RunTally cpu;
  cpu.seconds = tally.seconds;
  measure_cpu(window, options.daemon_pid, *options.interrupted, cpu);
  sender.join();
  // Frames in flight when the sender stopped are received and counted.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  stop.store(true, std::memory_order_release);
  for (Receiver& r : receivers) r.thread.join();
  if (sender_error) std::rethrow_exception(sender_error);
  for (const Receiver& r : receivers) {
    if (r.error) std::rethrow_exception(r.error);
  }
  tally.tool_cpu_percent = cpu.tool_cpu_percent;
  tally.load_average = cpu.load_average;
  tally.seconds = cpu.seconds;
  tally.daemon_cpu_percent = cpu.daemon_cpu_percent;
  tally.rigs.resize(frames.size());
  for (const Receiver& r : receivers) {
    for (std::size_t i = 0; i < r.tallies.size(); ++i) tally.rigs[i].merge(r.tallies[i]);
  }
  return tally;
}

}  // namespace facerelay::load
