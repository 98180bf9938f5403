#include "core/units.h"

#include <cctype>
#include <string>

namespace facerelay {

std::optional<Units> parse_units(std::string_view name) {
  std::string u;
  for (const char c : name) u += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (u == "mm" || u == "millimeter" || u == "millimeters" || u == "millimetre" ||
      u == "millimetres") {
    return Units::Millimetres;
  }
  if (u == "cm" || u == "centimeter" || u == "centimeters" || u == "centimetre" ||
      u == "centimetres") {
    return Units::Centimetres;
  }
  if (u == "m" || u == "meter" || u == "meters" || u == "metre" || u == "metres") {
    return Units::Metres;
  }
  return std::nullopt;
}

}  // namespace facerelay
