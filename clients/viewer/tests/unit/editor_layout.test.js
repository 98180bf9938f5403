import { readFileSync } from "node:fs";
import { describe, expect, it } from "vitest";
import { LayoutModel, canonicalUnit } from "../../src/editor/layout_model.js";

const ict39Text = readFileSync(new URL("../../../../data/ict-facekit/markers/ict39.json", import.meta.url), "utf8");

/** A three-marker layout with fields the editor does not know. */
function small() {
  return {
    layout: "tri",
    topology: "a test",
    units: "mm",
    note: "kept",
    markers: [
      { name: "A", vertex: 0, fit_distance_mm: 0.4 },
      { name: "B", vertex: 5 },
      { name: "C", vertex: 9 },
    ],
    key_triangles: [["A", "B", "C"]],
    rigid: ["A"],
    mouth_corners: ["B", "C"],
    upper_lip: [],
    lower_lip: ["C"],
  };
}

describe("layout model", () => {
  it("reads ict39 and writes it back field for field", () => {
    const model = LayoutModel.fromText(ict39Text);
    expect(model.markerCount).toBe(39);
    expect(model.units).toBe("cm");
    expect(model.problems(26719)).toEqual([]);
    expect(JSON.parse(model.toText())).toEqual(JSON.parse(ict39Text));
    // the bundled layouts' own formatting: one space, keys in the file's order
    expect(model.toText()).toBe(ict39Text.endsWith("\n") ? ict39Text : `${ict39Text}\n`);
  });

  it("moves a marker and sets roles, keeping every other field", () => {
    const model = new LayoutModel(small());
    model.moveMarker(0, 7);
    model.setRole("rigid", "B", true);
    model.setRole("rigid", "A", false);
    model.setRole("upper_lip", "A", true);
    const saved = JSON.parse(model.toText());
    expect(saved.markers[0]).toEqual({ name: "A", vertex: 7, fit_distance_mm: 0.4 });
    expect(saved.rigid).toEqual(["B"]);
    expect(saved.upper_lip).toEqual(["A"]);
    expect(saved.note).toBe("kept");
    expect(saved.key_triangles).toEqual([["A", "B", "C"]]);
    expect(model.problems(10)).toEqual([]);
    expect(() => model.moveMarker(0, -1)).toThrow(/non-negative/);
  });

  it("swaps mouth corners: a marker holds one corner, a corner one marker", () => {
    const model = new LayoutModel(small());
    expect(model.mouthCorner("B")).toBe("right");
    model.setMouthCorner("C", "right"); // C leaves left, takes right from B
    expect(model.root.mouth_corners).toEqual(["C", null]);
    expect(model.problems(10)).toEqual(["mouth_corners: must be exactly two markers [right, left], has 1 (C, none)"]);
    model.setMouthCorner("B", "left");
    expect(model.root.mouth_corners).toEqual(["C", "B"]);
    expect(model.problems(10)).toEqual([]);
  });

  it("finds what read_marker_layout refuses", () => {
    const model = new LayoutModel(small());
    model.moveMarker(1, 0); // onto A's vertex
    expect(model.problems(10)).toEqual(["markers[1].vertex: vertex 0 of 'B' already holds marker 'A'"]);
    model.moveMarker(1, 10);
    expect(model.problems(10)).toEqual(["markers[1].vertex: vertex 10 of 'B' not below the mesh's 10 vertices"]);
    expect(model.problems()).toEqual([]); // no mesh: no range
    const bad = small();
    bad.rigid = ["A", "Z", "A"];
    bad.mouth_corners = ["B"];
    bad.units = "inch";
    bad.key_triangles = [["A", "B", "Q"]];
    delete bad.upper_lip;
    expect(new LayoutModel(bad).problems(10)).toEqual([
      'units: must be "cm", "mm" or "m", got "inch"',
      "key_triangles[0][2]: unknown marker 'Q'",
      "rigid[1]: unknown marker 'Z'",
      "rigid[2]: marker 'A' repeated",
      "upper_lip: missing",
      "mouth_corners: must be exactly two markers [right, left], has 1 (B)",
    ]);
    const twice = small();
    twice.markers[2].name = "A";
    expect(new LayoutModel(twice).problems(10)[0]).toBe("markers[2].name: duplicate marker name 'A'");
  });

  it("refuses what is not a layout, naming why", () => {
    expect(() => LayoutModel.fromText("{")).toThrow(/bad JSON/);
    expect(() => LayoutModel.fromText("[]")).toThrow(/top level/);
    expect(() => LayoutModel.fromText('{"markers": []}')).toThrow(/non-empty/);
  });

  it("knows the unit names core's parse_units knows", () => {
    expect(canonicalUnit("Centimetres")).toBe("cm");
    expect(canonicalUnit("mm")).toBe("mm");
    expect(canonicalUnit("metre")).toBe("m");
    expect(canonicalUnit("inch")).toBe(null);
  });
});

describe("placement fit distances", () => {
  it("finds the field place writes and knows which markers moved", () => {
    const model = new LayoutModel(small());
    expect(model.fitDistanceKey()).toBe("fit_distance_mm");
    expect(LayoutModel.fromText(ict39Text).fitDistanceKey()).toBe(null);
    model.moveMarker(0, 3);
    expect(model.isMoved(0)).toBe(true);
    expect(model.isMoved(1)).toBe(false);
    model.moveMarker(0, 0);
    expect(model.isMoved(0)).toBe(false);
  });
});
