// One rig drawn with three.js: its own scene (lights, the mesh, the markers), updated
// from each frame's positions with normals recomputed.
import * as THREE from "three";
import { vertexNormals } from "./normals.js";
import { heatColors } from "./heatmap.js";
import { metersPerUnit } from "./units.js";

/** Part colours by the mesh part's name (the ICT kit's materials). */
export function partColor(name) {
  const n = name.toLowerCase();
  if (n.includes("eye")) return 0xf4f4f0;
  if (n.includes("teeth") || n.includes("tooth")) return 0xfffbe8;
  if (n.includes("gum") || n.includes("mouth") || n.includes("tongue")) return 0xb0505a;
  return 0xd9a88f;
}

/** The heat map's full scale: red at 1.5 cm from rest. */
const HEAT_FULL_SCALE_M = 0.015;

export class RigView {
  /** `mesh`: rigMesh(...) of the rig. Lengths inside are the rig's unit; the scene
   *  scales them to meters. */
  constructor(mesh) {
    this.mesh = mesh;
    this.metersPerUnit = metersPerUnit(mesh.unit);
    this.heatFullScale = HEAT_FULL_SCALE_M / this.metersPerUnit;
    const v = mesh.vertexCount;
    this.positions = new Float32Array(mesh.rest);
    this.normals = vertexNormals(this.positions, mesh.triangles);
    this.colors = new Float32Array(3 * v).fill(1);

    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(this.positions, 3).setUsage(THREE.DynamicDrawUsage));
    geometry.setAttribute("normal", new THREE.BufferAttribute(this.normals, 3).setUsage(THREE.DynamicDrawUsage));
    geometry.setAttribute("color", new THREE.BufferAttribute(this.colors, 3).setUsage(THREE.DynamicDrawUsage));
    geometry.setIndex(new THREE.BufferAttribute(mesh.triangles, 1));
    this.materials = mesh.parts.map((part, i) => {
      geometry.addGroup(3 * part.firstTriangle, 3 * part.triangleCount, i);
      // Lambert: the cheapest lit shading, for software GL
      return new THREE.MeshLambertMaterial({ color: partColor(part.name), side: THREE.FrontSide });
    });
    geometry.computeBoundingBox();
    this.geometry = geometry;

    const box = geometry.boundingBox;
    this.center = box.getCenter(new THREE.Vector3());
    this.radius = box.getSize(new THREE.Vector3()).length() / 2;

    this.scene = new THREE.Scene();
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 1.6));
    const key = new THREE.DirectionalLight(0xffffff, 1.8);
    key.position.set(0.5, 0.8, 1);
    this.scene.add(key);
    // rig unit → meters, rest centre at the origin
    this.root = new THREE.Group();
    this.root.scale.setScalar(this.metersPerUnit);
    this.root.position.copy(this.center).multiplyScalar(-this.metersPerUnit);
    this.scene.add(this.root);
    // the head pose, when applied; identity when stabilised
    this.poseGroup = new THREE.Group();
    this.root.add(this.poseGroup);
    this.object = new THREE.Mesh(geometry, this.materials);
    this.poseGroup.add(this.object);
    // markers in capture space: stabilised by the inverse pose unless the pose is applied
    this.markerGroup = new THREE.Group();
    this.markerGroup.matrixAutoUpdate = false;
    this.root.add(this.markerGroup);
    this.markerGeometry = new THREE.BufferGeometry();
    this.markerGeometry.setAttribute("position", new THREE.BufferAttribute(new Float32Array(3 * 256), 3));
    this.markerGeometry.setDrawRange(0, 0);
    this.markers = new THREE.Points(this.markerGeometry, new THREE.PointsMaterial({ color: 0x00e0ff, size: 5, sizeAttenuation: false, depthTest: false }));
    this.markers.frustumCulled = false;
    this.markers.renderOrder = 1;
    this.markerGroup.add(this.markers);

    this.isHeatMap = false;
    this.isPoseApplied = false;
    this.pose = null;
    this.displacement = 0;
  }

  /** Shows `positions` (Float32Array 3V, rig unit, head frame) with `pose`
   *  (VertexFrame.head_pose, or null). Returns the largest distance from rest. */
  show(positions, pose) {
    this.positions.set(positions);
    vertexNormals(this.positions, this.mesh.triangles, this.normals);
    this.displacement = heatColors(this.positions, this.mesh.rest, this.heatFullScale, this.isHeatMap ? this.colors : null);
    const attributes = this.geometry.attributes;
    attributes.position.needsUpdate = true;
    attributes.normal.needsUpdate = true;
    if (this.isHeatMap) attributes.color.needsUpdate = true;
    this.pose = pose;
    this.placePose();
    return this.displacement;
  }

  /** Markers (compact Float32Array 3K, rig unit, capture space). */
  showMarkers(markers) {
    const attribute = this.markerGeometry.attributes.position;
    const count = Math.min(markers.length / 3, attribute.count);
    attribute.array.set(markers.subarray(0, 3 * count));
    attribute.needsUpdate = true;
    this.markerGeometry.setDrawRange(0, count);
  }

  setMarkersVisible(isVisible) { this.markers.visible = isVisible; }

  setWireframe(isWireframe) {
    for (const m of this.materials) m.wireframe = isWireframe;
  }

  setHeatMap(isHeatMap) {
    this.isHeatMap = isHeatMap;
    for (const m of this.materials) {
      m.vertexColors = isHeatMap;
      m.color.set(isHeatMap ? 0xffffff : partColor(this.mesh.parts[this.materials.indexOf(m)].name));
      m.needsUpdate = true;
    }
    if (isHeatMap) {
      heatColors(this.positions, this.mesh.rest, this.heatFullScale, this.colors);
      this.geometry.attributes.color.needsUpdate = true;
    }
  }

  setPoseApplied(isApplied) {
    this.isPoseApplied = isApplied;
    this.placePose();
  }

  placePose() {
    const p = this.pose;
    const matrix = new THREE.Matrix4();
    if (p?.rotation && p?.translation) {
      const q = new THREE.Quaternion(p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w);
      if (q.lengthSq() > 0) q.normalize(); else q.identity();
      matrix.compose(new THREE.Vector3(p.translation.x, p.translation.y, p.translation.z), q, new THREE.Vector3(1, 1, 1));
    }
    if (this.isPoseApplied) {
      this.poseGroup.matrix.copy(matrix);
      this.markerGroup.matrix.identity();
    } else {
      this.poseGroup.matrix.identity();
      this.markerGroup.matrix.copy(matrix).invert();
    }
    this.poseGroup.matrixAutoUpdate = false;
    this.poseGroup.matrixWorldNeedsUpdate = true;
    this.markerGroup.matrixWorldNeedsUpdate = true;
  }

  /** The screen rectangle (CSS pixels, in a viewport at x0 of width w, height h seen by
   *  `camera`) of the vertices moved more than `fraction` of the largest displacement:
   *  where the face moves (the mouth and jaw, for a jaw opening). */
  movingRegion(camera, x0, w, h, fraction = 0.5) {
    this.scene.updateMatrixWorld(true);
    const world = this.object.matrixWorld;
    const rest = this.mesh.rest, p = this.positions, threshold = fraction * this.displacement;
    const v = new THREE.Vector3();
    let xMin = Infinity, xMax = -Infinity, yMin = Infinity, yMax = -Infinity, count = 0;
    for (let i = 0; i < p.length; i += 3) {
      if (Math.hypot(p[i] - rest[i], p[i + 1] - rest[i + 1], p[i + 2] - rest[i + 2]) <= threshold) continue;
      v.set(p[i], p[i + 1], p[i + 2]).applyMatrix4(world).project(camera);
      const x = x0 + ((v.x + 1) / 2) * w, y = ((1 - v.y) / 2) * h;
      xMin = Math.min(xMin, x); xMax = Math.max(xMax, x); yMin = Math.min(yMin, y); yMax = Math.max(yMax, y);
      ++count;
    }
    return count === 0 ? null : { x: xMin, y: yMin, width: xMax - xMin, height: yMax - yMin, vertices: count };
  }

  dispose() {
    this.geometry.dispose();
    this.markerGeometry.dispose();
    for (const m of this.materials) m.dispose();
    this.markers.material.dispose();
  }
}
