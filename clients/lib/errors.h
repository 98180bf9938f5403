#pragma once
// Typed exceptions of the client library. Messages name the function, the peer and the
// offending value ("Client::request: list_rigs: no reply from 127.0.0.1:7401 within
// 5000 ms").

#include <cstdint>
#include <stdexcept>
#include <string>

#include "proto/facerelay.pb.h"

namespace facerelay::client {

/// Base of every error the client library throws.
class ClientError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The connection could not be made, was closed by the peer or failed.
class ConnectionError : public ClientError {
 public:
  using ClientError::ClientError;
};

/// An operation did not complete within its timeout.
class TimeoutError : public ClientError {
 public:
  using ClientError::ClientError;
};

/// The peer sent something the protocol does not allow: a broken length prefix, a
/// message that is not an `Envelope`, a vertex payload of the wrong size.
class ProtocolError : public ClientError {
 public:
  using ClientError::ClientError;
};

/// The daemon answered a request with a status other than STATUS_CODE_OK.
class RequestError : public ClientError {
 public:
  RequestError(const std::string& what, v1::StatusCode status, std::string server_message)
      : ClientError(what), status_(status), server_message_(std::move(server_message)) {}

  /// The reply's status.
  v1::StatusCode status() const { return status_; }
  /// The reply's message, as the daemon wrote it.
  const std::string& server_message() const { return server_message_; }

 private:
  v1::StatusCode status_;
  std::string server_message_;
};

}  // namespace facerelay::client
