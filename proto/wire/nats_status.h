#pragma once
// libnats's status as a sentence, for the daemon's and the client library's errors: the
// status's text, and the thread's last error when it adds to it. Header only: included by
// code built with libnats (FACERELAY_HAS_NATS), which links facerelay::nats.

#include <nats/nats.h>

#include <string>
#include <string_view>

namespace facerelay::wire {

inline std::string nats_status_text(natsStatus status) {
  std::string text = natsStatus_GetText(status);
  const char* last = nats_GetLastError(nullptr);
  // The thread's last error repeats the status, with where in libnats it was raised.
  if (last != nullptr && *last != '\0' &&
      std::string_view(last).find(text) == std::string_view::npos)
    text += std::string(": ") + last;
  return text;
}

}  // namespace facerelay::wire
