#include "server/websocket_origin.h"

#include <algorithm>
#include <cctype>
#include <string>

#include <boost/asio/ip/address.hpp>

namespace facerelay::server {

namespace {

std::string lowercase(std::string_view text) {
  std::string lower(text);
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return lower;
}

// The host of `authority` (host[:port], IPv6 in brackets), without the port.
std::string_view host_of(std::string_view authority) {
  if (authority.starts_with('[')) {
    const std::size_t end = authority.find(']');
    return end == std::string_view::npos ? std::string_view() : authority.substr(1, end - 1);
  }
  return authority.substr(0, authority.find(':'));
}

bool is_literal_or_localhost(std::string_view host) {
  if (host == "localhost") return true;
  boost::system::error_code ec;
  (void)boost::asio::ip::make_address(std::string(host), ec);
  return !ec;
}

}  // namespace

bool is_allowed_origin(std::string_view origin, std::string_view host) {
  if (origin.empty()) return true;
  const std::string lower_origin = lowercase(origin);
  std::string_view authority(lower_origin);
  if (authority.starts_with("http://")) {
    authority.remove_prefix(7);
  } else if (authority.starts_with("https://")) {
    authority.remove_prefix(8);
  } else {
    return false;  // "null", another scheme
  }
  if (authority.empty() || authority.find_first_of("/?#@ ") != std::string_view::npos) {
    return false;
  }
  const std::string lower_host = lowercase(host);
  if (authority != lower_host) return false;
  return is_literal_or_localhost(host_of(lower_host));
}

}  // namespace facerelay::server
