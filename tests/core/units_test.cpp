#include "core/units.h"

#include <gtest/gtest.h>

namespace facerelay {
namespace {

TEST(Units, ParseKnowsSymbolsAndSpelledOutNames) {
  EXPECT_EQ(parse_units("mm"), Units::Millimetres);
  EXPECT_EQ(parse_units("Millimetres"), Units::Millimetres);
  EXPECT_EQ(parse_units("millimeter"), Units::Millimetres);
  EXPECT_EQ(parse_units("CM"), Units::Centimetres);
  EXPECT_EQ(parse_units("centimeters"), Units::Centimetres);
  EXPECT_EQ(parse_units("m"), Units::Metres);
  EXPECT_EQ(parse_units("metre"), Units::Metres);
  EXPECT_FALSE(parse_units(""));
  EXPECT_FALSE(parse_units("inch"));
  EXPECT_FALSE(parse_units(" mm"));
  for (const Units u : {Units::Millimetres, Units::Centimetres, Units::Metres})
    EXPECT_EQ(parse_units(units_name(u)), u);
}

TEST(Units, ScaleConvertsBetweenUnits) {
  EXPECT_EQ(unit_scale(Units::Centimetres, Units::Millimetres), 10.0);
  EXPECT_EQ(unit_scale(Units::Millimetres, Units::Centimetres), 0.1);
  EXPECT_EQ(unit_scale(Units::Metres, Units::Millimetres), 1000.0);
  EXPECT_EQ(unit_scale(Units::Metres, Units::Metres), 1.0);
}

}  // namespace
}  // namespace facerelay
