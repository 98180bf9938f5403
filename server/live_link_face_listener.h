#pragma once
// The Live Link Face port: Epic's iPhone app streams one UDP datagram per captured frame
// (wire/live_link_face_packet.h); each is decoded, its curves turned into the actor's
// virtual markers by the face kit (core's CurveMarkers: the curves on the kit's actor,
// head rotation from the head curves, as `facerelay-kit synth --head-motion take` does
// offline) and handed to Ingest as a marker frame of the device's source, so bindings,
// calibration, marker forwarding and subscribers work as for any marker stream.
//
// Devices: one source per device id, named by the subject name. A device takes a slot
// of `max_devices`: slot i is source `first_source_id + i`, so the first device heard is
// always the first id (a rig can be bound to it before the phone is on). The source's
// StreamDescription (revision 1, the layout's marker names, unit centimetres, the rate of
// the datagram's frame time) is given to Ingest when the device is first heard, and again
// with the next revision when its subject name changes. A device silent for `timeout` is
// marked stale (logged, facerelay_live_link_face_device_stale = 1) and live again on its
// next datagram; when every slot is taken, a new device takes the slot of the device
// stale the longest (the source id passes to it, with a new revision), or, with no stale
// one, is dropped (reason live_link_face_device_limit). So what a sender can make the
// daemon hold is bounded by `max_devices`, however many device ids it invents.
//
// Frames: a full datagram is a frame of every marker valid; a header-only one (no face,
// presumably) a frame of every marker invalid, as synth() records a lost frame. Each
// frame's sequence is its slot's count of frames, its capture time the CLOCK_REALTIME of
// the datagram's arrival (the app sends no wall-clock time), its timecode the frame time
// (frame number at numerator / denominator, the subframe in thousandths). Bad datagrams
// are counted by reason (kLiveLinkFaceShort, ...Truncated, ...WrongVersion,
// ...WrongCount, ...NonFinite) and dropped.
//
// Everything runs on the listener's strand; the counters are read under a mutex.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/udp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>

#include "core/curve_markers.h"
#include "proto/facerelay.pb.h"
#include "proto/wire/live_link_face_packet.h"
#include "server/bad_input.h"
#include "server/ingest.h"
#include "server/metrics.h"

namespace facerelay::server {

/// The limits of a LiveLinkFaceListener, from ServerOptions (options.h documents each).
struct LiveLinkFaceOptions {
  std::uint32_t first_source_id = 1000;
  std::size_t max_devices = 8;
  std::chrono::milliseconds timeout{1000};
};

/// One device as the listener last saw it.
struct LiveLinkFaceDevice {
  std::string device_id;
  std::string subject_name;
  std::uint32_t source_id = 0;
  std::uint32_t revision = 0;
  std::uint64_t frames = 0;       ///< frames handed to ingest (sequence of the last)
  std::uint64_t lost_frames = 0;  ///< of them header-only (no face tracked)
  std::uint64_t stale_count = 0;  ///< times it went stale
  bool is_stale = false;
};

class LiveLinkFaceListener {
 public:
  /// Binds `endpoint` (port 0: ephemeral).
  /// \param markers the face kit's marker synthesis, with the 61 curve names of the
  ///        datagram (wire::live_link_face_curve_names()) in their order
  /// \throw boost::system::system_error when the port cannot be bound.
  /// \throw std::invalid_argument when `markers` does not take the 61 curves.
  LiveLinkFaceListener(boost::asio::io_context& io, const boost::asio::ip::udp::endpoint& endpoint,
                       std::shared_ptr<const CurveMarkers> markers, Ingest& ingest,
                       BadInputCounters& bad_input, LiveLinkFaceOptions options);

  std::uint16_t port() const { return port_; }

  /// Starts receiving and the staleness check. Call once.
  void start();
  /// Closes the socket and cancels the timer; idempotent, from any thread.
  void stop();

  /// The devices now, in slot order.
  std::vector<LiveLinkFaceDevice> devices() const;
  /// Datagrams received (good or bad).
  std::uint64_t datagrams() const;
  /// From a datagram's arrival to its frame handed to ingest (decode and markers).
  const LatencyHistogram& latency() const { return latency_; }

  /// Appends facerelay_live_link_face_datagrams_total, ..._frames_total{source_id,subject},
  /// ..._device_stale{source_id,subject} (gauge, 1 when stale) and
  /// ..._stale_total{source_id,subject}.
  void add_metrics(MetricsText& metrics) const;

 private:
  struct Slot {
    LiveLinkFaceDevice device;
    bool is_used = false;
    bool is_described = false;  // ingest has this device's description
    std::chrono::steady_clock::time_point last_heard;
  };

  void do_receive();
  void do_check_stale();
  void on_datagram(std::size_t size, std::chrono::steady_clock::time_point arrival,
                   std::uint64_t arrival_realtime_ns);
  // The slot of `device_id`, taking one for a new device; null when none is free.
  Slot* slot_of(const std::string& device_id, std::chrono::steady_clock::time_point now);
  void describe(const Slot& slot, double rate_hz);

  std::shared_ptr<const CurveMarkers> markers_;
  Ingest& ingest_;
  BadInputCounters& bad_input_;
  LiveLinkFaceOptions options_;
  boost::asio::strand<boost::asio::io_context::executor_type> strand_;
  boost::asio::ip::udp::socket socket_;
  boost::asio::ip::udp::endpoint sender_;
  boost::asio::steady_timer stale_timer_;
  std::vector<std::uint8_t> buffer_;
  std::uint16_t port_ = 0;
  bool is_stopping_ = false;  // on strand_
  LatencyHistogram latency_;

  // On strand_ only: the per-frame scratch.
  wire::LiveLinkFacePacket packet_;
  std::vector<double> curves_;
  std::vector<double> weights_;
  Vertices positions_cm_;
  std::vector<float> packed_;
  std::vector<std::uint8_t> validity_;
  v1::MarkerFrame frame_;

  mutable std::mutex mutex_;  // guards slots_ and datagrams_ (written on strand_)
  std::vector<Slot> slots_;
  std::uint64_t datagrams_ = 0;
};

}  // namespace facerelay::server
