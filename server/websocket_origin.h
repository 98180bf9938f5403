#pragma once
// Which pages may open the WebSocket transport (`GET /ws`, http_session.h). A browser
// sends the page's origin in `Origin` with every WebSocket upgrade and lets any page
// connect anywhere, so without this check a page of another site, opened in a browser on
// the daemon's host, could drive the daemon from loopback (where requests need no control
// token). Allowed:
// - no Origin header at all: a program, not a browser page (it could send any header, so
//   the Origin is no authentication; the control token and the loopback rule apply);
// - an `http://` or `https://` Origin whose host[:port] equals the request's Host header
//   (case-insensitively): the daemon's own pages, the viewer it serves, provided that host
//   is an IP address literal (`127.0.0.1:7402`, `[::1]:7402`) or `localhost`. A name that
//   resolves elsewhere is refused even when Origin and Host agree: a DNS-rebinding page
//   (evil.example rebound to 127.0.0.1) sends Origin and Host both `evil.example:7402`.
// Everything else is refused (origin_refused, 403), including `Origin: null`.

#include <string_view>

namespace facerelay::server {

/// True when an upgrade with these `Origin` (empty: none) and `Host` headers may go on.
bool is_allowed_origin(std::string_view origin, std::string_view host);

}  // namespace facerelay::server
