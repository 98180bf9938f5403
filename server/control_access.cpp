#include "server/control_access.h"

#include <cstddef>

#include <boost/asio/ip/address_v4.hpp>
#include <boost/asio/ip/address_v6.hpp>

namespace facerelay::server {
namespace {

// Compares without an early exit, so the time taken does not tell how much matched.
// \pre !token.empty()
bool same_token(std::string_view given, std::string_view token) {
  unsigned char difference = given.size() == token.size() ? 0 : 1;
  for (std::size_t i = 0; i < given.size(); ++i) {
    difference |= static_cast<unsigned char>(given[i] ^ token[i % token.size()]);
  }
  return difference == 0;
}

}  // namespace

bool is_loopback_peer(const boost::asio::ip::address& address) {
  if (address.is_loopback()) return true;
  return address.is_v6() && address.to_v6().is_v4_mapped() &&
         boost::asio::ip::make_address_v4(boost::asio::ip::v4_mapped, address.to_v6())
             .is_loopback();
}

ControlAccess control_access(std::string_view daemon_token, std::string_view hello_token,
                             bool is_loopback_peer) {
  if (daemon_token.empty()) {
    return is_loopback_peer ? ControlAccess::kControl : ControlAccess::kNoControl;
  }
  if (hello_token.empty()) return ControlAccess::kNoControl;
  return same_token(hello_token, daemon_token) ? ControlAccess::kControl
                                               : ControlAccess::kWrongToken;
}

}  // namespace facerelay::server
