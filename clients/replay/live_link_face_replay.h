#pragma once
// facerelay-replay --live-link-face HOST:PORT: a Live Link Face CSV take played as the
// iPhone app streams it (one datagram per row, client/live_link_face_sender.h), at the
// take's own pacing.

#include <csignal>
#include <string>
#include <vector>

namespace facerelay::replay {

/// The usage lines of the mode, appended to facerelay-replay's.
extern const char* const kLiveLinkFaceUsage;

/// Whether `args` ask for the mode (hold --live-link-face).
bool wants_live_link_face(const std::vector<std::string>& args);

/// Runs the mode; returns the exit status (0). Stops early when `stop` becomes non-zero.
/// \throw cli::UsageError on a bad option; facerelay errors when the take cannot be read
///        or the socket fails.
int run_live_link_face(const std::vector<std::string>& args,
                       const volatile std::sig_atomic_t& stop);

}  // namespace facerelay::replay
