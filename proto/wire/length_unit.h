#pragma once
// The wire's `LengthUnit` and core's `Units`, one to one: every length on the wire says
// its unit, and the daemon and the clients convert through core/units.h.

#include <optional>

#include "core/units.h"
#include "proto/facerelay.pb.h"

namespace facerelay::wire {

/// The core unit of a wire unit; empty for LENGTH_UNIT_UNSPECIFIED and unknown values.
std::optional<Units> units_of(v1::LengthUnit unit);

/// The wire unit of a core unit.
v1::LengthUnit length_unit(Units units);

}  // namespace facerelay::wire
