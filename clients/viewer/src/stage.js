// The canvas: one three.js renderer, each rig in its own column, one orbit camera for
// all of them.
import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

export class Stage {
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: false });
    this.renderer.setPixelRatio(1);
    this.renderer.setClearColor(0x20232a);
    container.appendChild(this.renderer.domElement);
    this.camera = new THREE.PerspectiveCamera(30, 1, 0.01, 100);
    this.camera.position.set(0, 0, 0.9);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = false;
    this.views = [];
    this.fitted = 0;
    // Software GL spends a core on every picture: draw only when something changed.
    this.isDirty = true;
    this.controls.addEventListener("change", () => this.invalidate());
  }

  /** Asks for a new picture at the next animation frame. */
  invalidate() { this.isDirty = true; }

  setViews(views) {
    this.views = views;
    this.invalidate();
    const radius = Math.max(0.05, ...views.map((v) => v.radius * v.metersPerUnit));
    if (views.length > 0 && Math.abs(radius - this.fitted) > 1e-6) {
      this.fitted = radius;
      this.camera.position.set(0, 0, 3.2 * radius);
      this.camera.near = radius / 50;
      this.camera.far = radius * 50;
      this.controls.target.set(0, 0, 0);
      this.controls.update();
    }
  }

  size() {
    return { width: this.container.clientWidth, height: this.container.clientHeight };
  }

  /** Column i's rectangle in CSS pixels. */
  column(i) {
    const { width, height } = this.size();
    const w = width / Math.max(1, this.views.length);
    return { x: i * w, width: w, height };
  }

  /** Draws the rigs when something changed since the last picture; returns whether. */
  render() {
    const { width, height } = this.size();
    const canvas = this.renderer.domElement;
    if (canvas.width !== width || canvas.height !== height) {
      this.renderer.setSize(width, height, false);
      this.isDirty = true;
    }
    if (!this.isDirty) return false;
    this.isDirty = false;
    this.renderer.setScissorTest(true);
    this.renderer.setScissor(0, 0, width, height);
    this.renderer.clear();
    this.views.forEach((view, i) => {
      const c = this.column(i);
      this.renderer.setViewport(c.x, 0, c.width, c.height);
      this.renderer.setScissor(c.x, 0, c.width, c.height);
      this.camera.aspect = c.width / c.height;
      this.camera.updateProjectionMatrix();
      this.renderer.render(view.scene, this.camera);
    });
    return true;
  }

  /** The moving region of view i on the screen (see RigView.movingRegion). */
  movingRegion(i, fraction) {
    const c = this.column(i);
    this.camera.aspect = c.width / c.height;
    this.camera.updateProjectionMatrix();
    return this.views[i].movingRegion(this.camera, c.x, c.width, c.height, fraction);
  }
}
