// The grasp viewer shared by the dashboard (/ui) and `graspgrid view`: an object mesh and its
// grasps drawn as line gripper markers, coloured by label. Payloads are graspgrid.io.viewer's
// (mesh: flat vertices [m] + faces; grasps: flat positions [m], quaternions w,x,y,z, label codes,
// the marker's segments in the ACRONYM hand frame). THREE is passed in rather than imported, so
// this module loads the same way from the dashboard, a file or a blob URL.

const BACKGROUND = 0xf4f6f8;

export function createViewer(THREE, container, { label = "3D view of the object and its grasps" } = {}) {
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  renderer.setClearColor(BACKGROUND, 1);
  const canvas = renderer.domElement;
  canvas.tabIndex = 0;
  canvas.setAttribute("role", "img");
  canvas.setAttribute("aria-label", label + " (drag or arrow keys: rotate; wheel or +/-: zoom; R: reset)");
  canvas.className = "viewer-canvas";
  container.appendChild(canvas);

  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(40, 1, 0.001, 100);
  scene.add(new THREE.AmbientLight(0xffffff, 0.55));
  const light = new THREE.DirectionalLight(0xffffff, 1.6);
  camera.add(light);
  light.position.set(0.3, 0.5, 1);
  scene.add(camera);

  let objectMesh = null;
  let markers = null;
  const view = { target: new THREE.Vector3(), radius: 0.4, theta: 0.8, phi: 1.1, home: null };

  function place() {
    const { target, radius, theta, phi } = view;
    camera.position.set(
      target.x + radius * Math.sin(phi) * Math.cos(theta),
      target.y + radius * Math.sin(phi) * Math.sin(theta),
      target.z + radius * Math.cos(phi));
    camera.up.set(0, 0, 1);
    camera.lookAt(target);
  }

  function render() {
    place();
    renderer.render(scene, camera);
  }

  function resize() {
    const w = Math.max(container.clientWidth, 50);
    const h = Math.max(container.clientHeight, 50);
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    render();
  }

  function frame(bounds) {
    const lo = new THREE.Vector3(...bounds[0]);
    const hi = new THREE.Vector3(...bounds[1]);
    view.target.copy(lo).add(hi).multiplyScalar(0.5);
    // the markers reach ~0.11 m from the surface: leave room for them
    view.radius = 0.85 * (lo.distanceTo(hi) / 2 + 0.11) / Math.tan((camera.fov * Math.PI) / 360);
    view.home = { target: view.target.clone(), radius: view.radius, theta: 0.8, phi: 1.1 };
    camera.near = view.radius / 200;
    camera.far = view.radius * 20;
    camera.updateProjectionMatrix();
  }

  function setMesh(mesh) {
    if (objectMesh) { scene.remove(objectMesh); objectMesh.geometry.dispose(); }
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.Float32BufferAttribute(mesh.vertices, 3));
    g.setIndex(mesh.faces);
    const flat = g.toNonIndexed(); // faceted shading: box edges and hulls stay readable
    flat.computeVertexNormals();
    g.dispose();
    objectMesh = new THREE.Mesh(flat, new THREE.MeshLambertMaterial({ color: 0xaab4c0, side: THREE.DoubleSide }));
    scene.add(objectMesh);
    frame(mesh.bounds);
    render();
  }

  // Draws the first `limit` grasps whose label is not hidden; returns how many it drew.
  function setGrasps(grasps, { limit = Infinity, hidden = new Set() } = {}) {
    if (markers) { scene.remove(markers); markers.geometry.dispose(); markers = null; }
    const seg = grasps.marker_segments;
    const nPts = seg.length / 3;
    const colors = grasps.colors.map((c) => new THREE.Color(c));
    const pick = [];
    for (let i = 0; i < grasps.labels.length && pick.length < limit; i++) {
      if (!hidden.has(grasps.label_names[grasps.labels[i]])) pick.push(i);
    }
    const pos = new Float32Array(pick.length * nPts * 3);
    const col = new Float32Array(pick.length * nPts * 3);
    const q = new THREE.Quaternion();
    const v = new THREE.Vector3();
    let o = 0;
    for (const i of pick) {
      const P = grasps.positions, Q = grasps.quaternions;
      q.set(Q[4 * i + 1], Q[4 * i + 2], Q[4 * i + 3], Q[4 * i]); // three.js stores x, y, z, w
      const c = colors[grasps.labels[i]];
      for (let k = 0; k < nPts; k++) {
        v.set(seg[3 * k], seg[3 * k + 1], seg[3 * k + 2]).applyQuaternion(q);
        pos[o] = v.x + P[3 * i]; pos[o + 1] = v.y + P[3 * i + 1]; pos[o + 2] = v.z + P[3 * i + 2];
        col[o] = c.r; col[o + 1] = c.g; col[o + 2] = c.b;
        o += 3;
      }
    }
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(pos, 3));
    g.setAttribute("color", new THREE.BufferAttribute(col, 3));
    markers = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ vertexColors: true }));
    scene.add(markers);
    render();
    return pick.length;
  }

  // Orbit: drag to rotate, wheel to zoom; keyboard for the same once the canvas has focus.
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => { drag = { x: e.clientX, y: e.clientY }; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    rotate(-(e.clientX - drag.x) * 0.01, -(e.clientY - drag.y) * 0.01);
    drag = { x: e.clientX, y: e.clientY };
  });
  canvas.addEventListener("wheel", (e) => { e.preventDefault(); zoom(e.deltaY > 0 ? 1.1 : 1 / 1.1); }, { passive: false });
  canvas.addEventListener("keydown", (e) => {
    const keys = { ArrowLeft: () => rotate(0.1, 0), ArrowRight: () => rotate(-0.1, 0), ArrowUp: () => rotate(0, -0.1),
      ArrowDown: () => rotate(0, 0.1), "+": () => zoom(1 / 1.1), "=": () => zoom(1 / 1.1), "-": () => zoom(1.1),
      r: reset, R: reset };
    if (keys[e.key]) { e.preventDefault(); keys[e.key](); }
  });

  function rotate(dTheta, dPhi) {
    view.theta += dTheta;
    view.phi = Math.min(Math.max(view.phi + dPhi, 0.05), Math.PI - 0.05);
    render();
  }
  function zoom(f) { view.radius *= f; render(); }
  function reset() {
    if (view.home) Object.assign(view, { ...view.home, target: view.home.target.clone() });
    render();
  }

  const observer = new ResizeObserver(resize);
  observer.observe(container);
  resize();

  function dispose() {
    observer.disconnect();
    renderer.dispose();
    canvas.remove();
  }

  return { setMesh, setGrasps, render, resize, reset, dispose, canvas };
}

// Legend entries for the labels present in a grasp set: [{name, color, count}].
export function legendItems(grasps) {
  return grasps.label_names
    .map((name, i) => ({ name, color: grasps.colors[i], count: grasps.counts[name] || 0 }))
    .filter((item) => item.count > 0);
}

// Renders a legend into `el` (text nodes only: no HTML from data).
export function renderLegend(doc, el, grasps) {
  el.replaceChildren();
  for (const item of legendItems(grasps)) {
    const span = doc.createElement("span");
    span.className = "legend-item";
    const sw = doc.createElement("span");
    sw.className = "swatch";
    sw.style.backgroundColor = item.color;
    span.append(sw, doc.createTextNode(`${item.name} ${item.count.toLocaleString("en")} `));
    el.append(span);
  }
}

// The page `graspgrid view` writes: #view, #summary and #legend filled from the inlined payload.
export function mountStandalone(THREE, doc, data) {
  const v = createViewer(THREE, doc.getElementById("view"));
  v.setMesh(data.mesh);
  const drawn = v.setGrasps(data.grasps);
  doc.getElementById("summary").textContent =
    `${drawn.toLocaleString("en")} of ${data.grasps.total.toLocaleString("en")} grasps drawn`;
  renderLegend(doc, doc.getElementById("legend"), data.grasps);
  doc.body.dataset.rendered = String(drawn);
  return v;
}
