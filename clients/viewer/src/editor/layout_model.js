// A marker layout being edited (the schema of core/marker_layout.h, e.g.
// data/ict-facekit/markers/ict39.json): marker vertices and roles change, every other
// field of the file (key triangles, a marker's fit_distance_mm, notes) is kept as read.

/** The role lists of the schema, each a list of marker names. */
export const ROLE_LISTS = ["rigid", "upper_lip", "lower_lip"];

/** Unit names core's parse_units accepts, by the unit they name. */
const UNIT_NAMES = {
  mm: ["mm", "millimeter", "millimeters", "millimetre", "millimetres"],
  cm: ["cm", "centimeter", "centimeters", "centimetre", "centimetres"],
  m: ["m", "meter", "meters", "metre", "metres"],
};

/** "mm", "cm" or "m" for a unit name core's parse_units accepts, else null. */
export function canonicalUnit(name) {
  if (typeof name !== "string") return null;
  const lower = name.toLowerCase();
  return Object.keys(UNIT_NAMES).find((u) => UNIT_NAMES[u].includes(lower)) ?? null;
}

const isNameList = (value) => Array.isArray(value) && value.every((n) => typeof n === "string");

export class LayoutModel {
  /** `root`: the parsed layout file (an object); see fromText. */
  constructor(root) {
    if (root === null || typeof root !== "object" || Array.isArray(root)) {
      throw new Error("layout: the top level must be an object");
    }
    if (!Array.isArray(root.markers) || root.markers.length === 0) {
      throw new Error("layout: markers must be a non-empty array of {name, vertex}");
    }
    root.markers.forEach((m, i) => {
      if (m === null || typeof m !== "object" || Array.isArray(m)) throw new Error(`layout: markers[${i}] must be an object`);
    });
    this.root = structuredClone(root);
    this.loadedVertices = this.root.markers.map((m) => m.vertex);
  }

  /** A model of layout JSON `text`; throws an Error naming what is wrong. */
  static fromText(text) {
    let root;
    try {
      root = JSON.parse(text);
    } catch (error) {
      throw new Error(`layout: bad JSON: ${error.message}`);
    }
    return new LayoutModel(root);
  }

  get name() { return typeof this.root.layout === "string" ? this.root.layout : ""; }
  get units() { return this.root.units; }
  set units(unit) { this.root.units = unit; }
  get markers() { return this.root.markers; }
  get markerCount() { return this.root.markers.length; }

  /** Index of the marker named `name`, or -1. */
  indexOf(name) { return this.root.markers.findIndex((m) => m.name === name); }

  /** Whether marker `index` is on another vertex than the file had. */
  isMoved(index) { return this.root.markers[index].vertex !== this.loadedVertices[index]; }

  /** The markers' fit distance field, as `facerelay-rig place` writes it
   *  ("fit_distance_mm", any unit of the schema), or null when no marker has one. */
  fitDistanceKey() {
    for (const m of this.root.markers) {
      const key = Object.keys(m).find((k) => /^fit_distance_(mm|cm|m)$/.test(k) && typeof m[k] === "number");
      if (key) return key;
    }
    return null;
  }

  /** Puts marker `index` on `vertex` (its other fields are kept). */
  moveMarker(index, vertex) {
    if (!Number.isInteger(vertex) || vertex < 0) throw new Error(`moveMarker: vertex ${vertex} is not a non-negative integer`);
    this.root.markers[index].vertex = vertex;
  }

  /** Whether marker `name` is in role list `role` (one of ROLE_LISTS). */
  hasRole(role, name) { return isNameList(this.root[role]) && this.root[role].includes(name); }

  /** Adds marker `name` to role list `role` (at its end) or removes it. */
  setRole(role, name, isOn) {
    if (!ROLE_LISTS.includes(role)) throw new Error(`setRole: unknown role ${role}`);
    const list = Array.isArray(this.root[role]) ? this.root[role].filter((n) => n !== name) : [];
    if (isOn) list.push(name);
    this.root[role] = list;
  }

  /** "right", "left" or "" for marker `name` (mouth_corners is [right, left]). */
  mouthCorner(name) {
    const corners = this.root.mouth_corners;
    if (!Array.isArray(corners)) return "";
    if (corners[0] === name) return "right";
    if (corners[1] === name) return "left";
    return "";
  }

  /** Makes marker `name` the right or left mouth corner ("" for neither); the marker
   *  that held that corner loses it, and `name` leaves the other corner. */
  setMouthCorner(name, side) {
    const corners = Array.isArray(this.root.mouth_corners) ? [...this.root.mouth_corners] : [];
    while (corners.length < 2) corners.push(null);
    for (let k = 0; k < corners.length; ++k) if (corners[k] === name) corners[k] = null;
    if (side === "right") corners[0] = name;
    else if (side === "left") corners[1] = name;
    else if (side !== "") throw new Error(`setMouthCorner: side ${side} is not right, left or ""`);
    this.root.mouth_corners = corners;
  }

  /** What read_marker_layout, and MarkerLayout::check against a mesh of `vertexCount`
   *  vertices (when given), would refuse: one message per problem, [] when none. */
  problems(vertexCount = undefined) {
    const out = [];
    const root = this.root;
    if (canonicalUnit(root.units) === null) out.push(`units: must be "cm", "mm" or "m", got ${JSON.stringify(root.units)}`);
    for (const key of ["layout", "topology"]) {
      if (key in root && typeof root[key] !== "string") out.push(`${key}: must be a string`);
    }
    const known = new Set();
    const owner = new Map();
    root.markers.forEach((m, i) => {
      const entry = `markers[${i}]`;
      if (typeof m.name !== "string" || m.name === "") out.push(`${entry}.name: ${typeof m.name === "string" ? "empty" : "missing"}`);
      else if (known.has(m.name)) out.push(`${entry}.name: duplicate marker name '${m.name}'`);
      else known.add(m.name);
      if (!Number.isInteger(m.vertex) || m.vertex < 0) {
        out.push(`${entry}.vertex: must be a non-negative integer, got ${JSON.stringify(m.vertex)}`);
        return;
      }
      if (owner.has(m.vertex)) out.push(`${entry}.vertex: vertex ${m.vertex} of '${m.name}' already holds marker '${owner.get(m.vertex)}'`);
      else owner.set(m.vertex, m.name);
      if (vertexCount !== undefined && m.vertex >= vertexCount) {
        out.push(`${entry}.vertex: vertex ${m.vertex} of '${m.name}' not below the mesh's ${vertexCount} vertices`);
      }
    });
    const checkNames = (names, field) => {
      const seen = new Set();
      names.forEach((n, i) => {
        const entry = `${field}[${i}]`;
        // a mouth corner the editor took away: the "exactly two" message says so
        if (n === null && field === "mouth_corners") return;
        if (typeof n !== "string") out.push(`${entry}: must be a marker name, got ${JSON.stringify(n)}`);
        else if (!known.has(n)) out.push(`${entry}: unknown marker '${n}'`);
        else if (seen.has(n)) out.push(`${entry}: marker '${n}' repeated`);
        else seen.add(n);
      });
    };
    if ("key_triangles" in root) {
      if (!Array.isArray(root.key_triangles)) out.push("key_triangles: must be an array of marker-name triples");
      else {
        root.key_triangles.forEach((t, i) => {
          if (!Array.isArray(t) || t.length !== 3) out.push(`key_triangles[${i}]: must be three marker names`);
          else checkNames(t, `key_triangles[${i}]`);
        });
      }
    }
    for (const role of [...ROLE_LISTS, "mouth_corners"]) {
      if (!(role in root)) out.push(`${role}: missing`);
      else if (!Array.isArray(root[role])) out.push(`${role}: must be an array of marker names`);
      else checkNames(root[role], role);
    }
    if (Array.isArray(root.mouth_corners)) {
      const set = root.mouth_corners.filter((n) => typeof n === "string").length;
      if (root.mouth_corners.length !== 2 || set !== 2) {
        out.push(`mouth_corners: must be exactly two markers [right, left], has ${set} (${root.mouth_corners.map((n) => n ?? "none").join(", ")})`);
      }
    }
    return out;
  }

  /** The layout file's text: the file as read, with the edited vertices, roles and
   *  units; one-space indentation as the bundled layouts, a final newline. */
  toText() {
    return `${JSON.stringify(this.root, null, 1)}\n`;
  }
}
