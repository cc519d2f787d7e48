// The 3D panel of the job and evaluation pages: object mesh + grasp markers, with a limit control.
import * as THREE from "../vendor/three/three.module.min.js";
import { createViewer, renderLegend } from "../viewer.js";
import { api, errorBox, fmt, h } from "../lib.js";

// A panel that loads `graspsUrl(limit, options)` and the object's mesh; returns {el, load, dispose}.
// `options` are extra checkbox filters: [{name, label, checked}] passed to graspsUrl as {name: bool}.
export function grasp3d({ objectId, graspsUrl, what, options = [], initialLimit = 500 }) {
  const limit = h("input", { id: "max-markers", type: "number", min: 0, max: 20000, step: 50, value: initialLimit });
  const boxes = options.map((o) => h("input", { id: `opt-${o.name}`, type: "checkbox", checked: o.checked }));
  const reload = h("button", { type: "button", class: "secondary" }, "Reload");
  const summary = h("span", { dataset: { testid: "grasp-summary" }, "aria-live": "polite" });
  const legend = h("span", { class: "legend" });
  const problem = h("div");
  const stage = h("div", { class: "viewer", id: "viewer" });
  const el = h("section", { "aria-labelledby": "view-h", class: "card" },
    h("h2", { id: "view-h" }, `3D view: ${what}`),
    h("div", { class: "controls" },
      h("label", { for: "max-markers" }, "Max markers ", h("span", { class: "hint" }, "(deterministic subsample)")), limit,
      options.map((o, i) => h("span", {}, boxes[i], " ", h("label", { for: `opt-${o.name}` }, o.label))),
      reload, summary),
    h("div", {}, legend), problem, stage,
    h("p", { class: "hint" }, "Drag or use the arrow keys (canvas focused) to rotate, the wheel or +/− to zoom, R to reset. ",
      "Markers: the open Panda hand in the ACRONYM frame (approach +z, fingers ±x, pads at z = 0.1034 m, 0.08 m apart)."));
  let viewer = null;
  let meshLoaded = false;

  async function load() {
    problem.replaceChildren();
    summary.textContent = "Loading…";
    try {
      if (!viewer) viewer = createViewer(THREE, stage);
      if (!meshLoaded) {
        viewer.setMesh(await api(`/v1/objects/${objectId}/mesh`));
        meshLoaded = true;
      }
      const opts = Object.fromEntries(options.map((o, i) => [o.name, boxes[i].checked]));
      const n = Math.max(0, Math.min(20000, Number(limit.value) || 0));
      const grasps = await api(graspsUrl(n, opts));
      const drawn = viewer.setGrasps(grasps);
      summary.replaceChildren(
        h("span", { dataset: { testid: "grasps-shown" } }, fmt.int(drawn)), " of ",
        h("span", { dataset: { testid: "grasp-total" } }, fmt.int(grasps.total)), " grasps drawn");
      renderLegend(document, legend, grasps);
      stage.dataset.rendered = String(drawn);
    } catch (err) {
      summary.textContent = "";
      problem.replaceChildren(errorBox(err));
    }
  }
  reload.addEventListener("click", load);
  limit.addEventListener("change", load);
  boxes.forEach((b) => b.addEventListener("change", load));
  return { el, load, dispose: () => viewer && viewer.dispose() };
}
