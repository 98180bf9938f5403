// The header's controls: the rig list and the toggles, handed on as callbacks.

export class Controls {
  constructor(handlers) {
    this.handlers = handlers;
    this.list = document.getElementById("rig-list");
    const box = (id, handler) => {
      const input = document.getElementById(id);
      input.addEventListener("change", () => handler(input.checked));
      return input;
    };
    this.wireframeInput = box("wireframe", handlers.onWireframe);
    this.heatMapInput = box("heatmap", handlers.onHeatMap);
    this.markersInput = box("markers", handlers.onMarkers);
    this.poseInput = document.getElementById("pose");
    this.poseInput.addEventListener("change", () => handlers.onPose(this.poseApplied));
    this.pauseButton = document.getElementById("pause");
    this.pauseButton.addEventListener("click", () => handlers.onPause());
    this.stepButton = document.getElementById("step");
    this.stepBackButton = document.getElementById("step-back");
    this.stepButton.addEventListener("click", () => handlers.onStep(1));
    this.stepBackButton.addEventListener("click", () => handlers.onStep(-1));
  }

  get wireframe() { return this.wireframeInput.checked; }
  get heatMap() { return this.heatMapInput.checked; }
  get markers() { return this.markersInput.checked; }
  get poseApplied() { return this.poseInput.value === "applied"; }

  /** One checkbox per rig name, `chosen` ones checked. */
  setRigList(names, chosen) {
    this.list.innerHTML = "";
    for (const name of names) {
      const label = document.createElement("label");
      const input = document.createElement("input");
      input.type = "checkbox";
      input.value = name;
      input.checked = chosen.includes(name);
      input.addEventListener("change", () => {
        this.handlers.onWanted([...this.list.querySelectorAll("input:checked")].map((i) => i.value));
      });
      label.append(input, ` ${name}`);
      this.list.appendChild(label);
    }
  }

  setPaused(isPaused) {
    this.pauseButton.textContent = isPaused ? "resume" : "pause";
    this.stepButton.disabled = !isPaused;
    this.stepBackButton.disabled = !isPaused;
  }
}
