#pragma once
// Typed exceptions of facerelay's core (after pmp's InvalidInputException and
// SolverException). Messages name the function or file and the offending value.

#include <stdexcept>
#include <string>

namespace facerelay {

/// Broken input: a malformed file, an index out of range, a mesh the method cannot take.
class InvalidInputError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// A file could not be opened, read or written.
class IoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A numerical step did not reach a valid result (no convergence, a folded map).
class SolverError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace facerelay
