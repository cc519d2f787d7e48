// Submit: upload a mesh (POST /v1/objects), then a grid job on it (POST /v1/jobs).
import { api, ApiError, h } from "../lib.js";

const FORMATS = ["stl", "obj", "ply", "glb", "off"];

function field(id, label, input, hint) {
  return [h("label", { for: id }, label, hint ? [h("br"), h("span", { class: "hint" }, hint)] : null), input];
}

export function submitPage(root) {
  const file = h("input", { id: "mesh", type: "file", required: true, accept: FORMATS.map((f) => "." + f).join(",") });
  const format = h("select", { id: "format" }, h("option", { value: "" }, "from the file name"),
    FORMATS.map((f) => h("option", { value: f }, f.toUpperCase())));
  const scale = h("input", { id: "scale", type: "number", min: 0, step: "any", placeholder: "1 (metres)" });
  const name = h("input", { id: "name", type: "text", pattern: "[A-Za-z0-9_.\\-]{1,64}", placeholder: "from the file name" });
  const step = h("input", { id: "step", type: "number", min: 0.001, max: 0.1, step: 0.001, value: 0.02, required: true });
  const level = h("select", { id: "level" }, [0, 1, 2, 3, 4].map((l) =>
    h("option", { value: l, selected: l === 1 }, `L = ${l}: ${(72 * 8 ** l).toLocaleString("en")} orientations`)));
  const chunk = h("input", { id: "chunk", type: "number", min: 1, max: 16777216, step: 1, value: 4096, required: true });
  const gripper = h("select", { id: "gripper" }, h("option", { value: "franka_panda" }, "Franka Panda"));
  const sim = h("input", { id: "simulate", type: "checkbox", checked: true });
  const button = h("button", { type: "submit" }, "Upload and submit");
  const status = h("div", { class: "status", role: "status", id: "submit-status" });
  const form = h("form", { class: "stack card", id: "submit-form" },
    ...field("mesh", "Mesh file", file, "OBJ, STL, PLY, GLB or OFF; metres unless scaled"),
    ...field("format", "Format", format), ...field("scale", "Scale", scale, "multiply coordinates by this to get metres"),
    ...field("name", "Name", name), ...field("step", "Grid step [m]", step, "lattice spacing, 0.001–0.1"),
    ...field("level", "SO(3) level", level), ...field("chunk", "Chunk size [poses]", chunk),
    ...field("gripper", "Gripper", gripper),
    h("label", { for: "simulate" }, "Simulation"), h("span", {}, sim, " ", h("span", { class: "hint" }, "simulate feasible grasps in MuJoCo")),
    h("div", { class: "full" }, button), h("div", { class: "full" }, status));

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const f = file.files[0];
    if (!f) return;
    const ext = f.name.split(".").pop().toLowerCase();
    const fmtName = format.value || ext;
    if (!FORMATS.includes(fmtName)) { status.className = "alert"; status.textContent = `Unknown mesh format “${ext}”: pick one.`; return; }
    button.disabled = true;
    status.className = "status";
    try {
      status.textContent = "Uploading the mesh…";
      const q = new URLSearchParams({ format: fmtName });
      if (scale.value) q.set("scale", scale.value);
      const objName = name.value || f.name.replace(/\.[^.]+$/, "").replace(/[^A-Za-z0-9_.-]/g, "_").slice(0, 64);
      if (objName) q.set("name", objName);
      const obj = await api(`/v1/objects?${q}`, { method: "POST", body: await f.arrayBuffer(),
        headers: { "Content-Type": "application/octet-stream" } });
      status.textContent = `Object ${obj.object_id} stored; submitting the job…`;
      const job = await api("/v1/jobs", { method: "POST", body: {
        object_id: obj.object_id, chunk_size: Number(chunk.value),
        grid: { step: Number(step.value), so3_level: Number(level.value), gripper: gripper.value },
        simulation: sim.checked ? {} : null } });
      location.hash = `#/jobs?new=${job.job_id}`;
    } catch (err) {
      status.className = "alert";
      status.textContent = err instanceof ApiError ? `The controller refused: ${err.message}` : String(err);
    } finally {
      button.disabled = false;
    }
  });
  root.append(h("h1", {}, "Submit a job"), form);
  return () => {};
}
