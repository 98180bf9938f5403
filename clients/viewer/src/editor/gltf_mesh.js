// A GLB's primitives through three.js's GLTFLoader, numbered by their _STREAM_VERTEX
// attribute (mesh_files.js streamMesh).
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { streamMesh } from "./mesh_files.js";

/** The editor mesh of GLB bytes `buffer` (an ArrayBuffer), in metres. */
export async function readGlb(buffer, fileName) {
  let gltf;
  try {
    gltf = await new GLTFLoader().parseAsync(buffer, "");
  } catch (error) {
    throw new Error(`${fileName}: not a GLB three.js reads: ${error.message}`);
  }
  gltf.scene.updateMatrixWorld(true);
  const primitives = [];
  const point = new THREE.Vector3();
  gltf.scene.traverse((object) => {
    if (!object.isMesh) return;
    const geometry = object.geometry;
    const position = geometry.getAttribute("position");
    // GLTFLoader names an attribute it does not know by its glTF name in lower case.
    const stream = geometry.getAttribute("_stream_vertex");
    const positions = new Float32Array(3 * position.count);
    for (let i = 0; i < position.count; ++i) {
      point.fromBufferAttribute(position, i).applyMatrix4(object.matrixWorld);
      positions.set([point.x, point.y, point.z], 3 * i);
    }
    primitives.push({
      name: object.material?.name || object.name,
      positions,
      streamVertex: stream ? Array.from({ length: stream.count }, (_, i) => stream.getX(i)) : null,
      index: geometry.index ? geometry.index.array : null,
    });
  });
  return streamMesh(primitives, fileName);
}
