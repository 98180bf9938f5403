#pragma once
// Who may send control requests (issue 13): the rule a session applies to its peer's
// address and its Hello, as pure functions so that tests can check it for any peer.
//
// With a control token (`--control-token-file`), a connection may control when its
// Hello carries exactly that token, whatever its address; a Hello with another non-empty
// token is refused outright (PERMISSION_DENIED, the connection closed); one without a
// token is welcomed, but every request it sends (subscribe included) is answered
// PERMISSION_DENIED. Without a token, only loopback peers may send requests.

#include <string_view>

#include <boost/asio/ip/address.hpp>

namespace facerelay::server {

/// What a Hello gets.
enum class ControlAccess {
  kControl,     ///< welcomed; may send requests
  kNoControl,   ///< welcomed; requests are answered PERMISSION_DENIED
  kWrongToken,  ///< refused: a token that is not the daemon's (the connection is closed)
};

/// True for 127.0.0.0/8, ::1 and IPv4-mapped 127.0.0.0/8 (::ffff:127.x.y.z, a v4 peer of
/// a dual-stack socket).
bool is_loopback_peer(const boost::asio::ip::address& address);

/// The rule above. `daemon_token` empty: no token configured. The tokens are compared
/// in time that does not depend on how much of them matches.
ControlAccess control_access(std::string_view daemon_token, std::string_view hello_token,
                             bool is_loopback_peer);

}  // namespace facerelay::server
