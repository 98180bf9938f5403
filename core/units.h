#pragma once
// Length units: of a take's positions, of a marker stream on the wire, of a rig's mesh.
// Every length in facerelay carries one; conversions go through millimetres_per_unit.

#include <optional>
#include <string_view>

namespace facerelay {

/// A unit of length.
enum class Units { Millimetres, Centimetres, Metres };

/// How many millimetres one unit is.
inline double millimetres_per_unit(Units u) {
  switch (u) {
    case Units::Millimetres:
      return 1.0;
    case Units::Centimetres:
      return 10.0;
    case Units::Metres:
      return 1000.0;
  }
  return 1.0;
}

/// The unit's symbol as take files write it: "mm", "cm" or "m".
inline const char* units_name(Units u) {
  switch (u) {
    case Units::Millimetres:
      return "mm";
    case Units::Centimetres:
      return "cm";
    case Units::Metres:
      return "m";
  }
  return "mm";
}

/// The unit named by `name` ("mm", "cm", "m" and their spelled-out forms
/// "millimeter(s)", "millimetre(s)", ..., case-insensitive); empty for anything else.
std::optional<Units> parse_units(std::string_view name);

/// The factor that converts a length in `from` to a length in `to`
/// (millimetres_per_unit(from) / millimetres_per_unit(to)).
inline double unit_scale(Units from, Units to) {
  return millimetres_per_unit(from) / millimetres_per_unit(to);
}

}  // namespace facerelay
