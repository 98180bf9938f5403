#include "proto/wire/length_unit.h"

namespace facerelay::wire {

std::optional<Units> units_of(v1::LengthUnit unit) {
  switch (unit) {
    case v1::LENGTH_UNIT_MILLIMETER:
      return Units::Millimetres;
    case v1::LENGTH_UNIT_CENTIMETER:
      return Units::Centimetres;
    case v1::LENGTH_UNIT_METER:
      return Units::Metres;
    default:
      return std::nullopt;
  }
}

v1::LengthUnit length_unit(Units units) {
  switch (units) {
    case Units::Millimetres:
      return v1::LENGTH_UNIT_MILLIMETER;
    case Units::Centimetres:
      return v1::LENGTH_UNIT_CENTIMETER;
    case Units::Metres:
      return v1::LENGTH_UNIT_METER;
  }
  return v1::LENGTH_UNIT_UNSPECIFIED;
}

}  // namespace facerelay::wire
