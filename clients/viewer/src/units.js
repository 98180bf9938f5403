// Length units of the protocol (facerelay.v1.LengthUnit) and their conversion.
import { LengthUnit } from "./gen/facerelay_pb.js";

const METERS = {
  [LengthUnit.MILLIMETER]: 0.001,
  [LengthUnit.CENTIMETER]: 0.01,
  [LengthUnit.METER]: 1,
};
const NAMES = { [LengthUnit.MILLIMETER]: "mm", [LengthUnit.CENTIMETER]: "cm", [LengthUnit.METER]: "m" };

/** Meters per one `unit`; throws for LENGTH_UNIT_UNSPECIFIED or an unknown value. */
export function metersPerUnit(unit) {
  const m = METERS[unit];
  if (m === undefined) throw new Error(`metersPerUnit: length unit ${unit} is not mm, cm or m`);
  return m;
}

/** The factor that converts a length in unit `from` into unit `to`. */
export function unitFactor(from, to) {
  return metersPerUnit(from) / metersPerUnit(to);
}

/** "mm", "cm", "m", or "unit <n>?" for anything else. */
export function unitName(unit) {
  return NAMES[unit] ?? `unit ${unit}?`;
}
