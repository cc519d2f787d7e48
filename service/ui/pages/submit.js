// Submit: upload a mesh (POST /v1/objects) or pick an uploaded object (GET /v1/objects, its name beside the
// id), show the job's size (POST /v1/plans: poses, chunks, whether it needs confirming), then submit the grid
// job (POST /v1/jobs). Nothing starts before the size was shown. Grippers come from GET /v1/grippers.
import { api, ApiError, fmt as fmtLib, h } from "../lib.js";

const FORMATS = ["stl", "obj", "ply", "glb", "off"];

function field(id, label, input, hint) {
  return [h("label", { for: id }, label, hint ? [h("br"), h("span", { class: "hint" }, hint)] : null), input];
}

export function submitPage(root) {
  const source = h("select", { id: "object-source" }, h("option", { value: "" }, "Upload a new mesh"));
  const file = h("input", { id: "mesh", type: "file", required: true, accept: FORMATS.map((f) => "." + f).join(",") });
  const format = h("select", { id: "format" }, h("option", { value: "" }, "from the file name"),
    FORMATS.map((f) => h("option", { value: f }, f.toUpperCase())));
  const scale = h("input", { id: "scale", type: "number", min: 0, step: "any", placeholder: "1 (metres)" });
  const name = h("input", { id: "name", type: "text", pattern: "[A-Za-z0-9_.\\-]{1,64}", placeholder: "from the file name" });
  const step = h("input", { id: "step", type: "number", min: 0.001, max: 0.1, step: 0.001, value: 0.02, required: true });
  const level = h("select", { id: "level" }, [0, 1, 2, 3, 4].map((l) =>
    h("option", { value: l, selected: l === 1 }, `L = ${l}: ${(72 * 8 ** l).toLocaleString("en")} orientations`)));
  const chunk = h("input", { id: "chunk", type: "number", min: 1, max: 16777216, step: 1, value: 4096, required: true });
  const gripper = h("select", { id: "gripper" });  // filled from GET /v1/grippers, the default selected
  const sim = h("input", { id: "simulate", type: "checkbox", checked: true });
  const button = h("button", { type: "submit", id: "submit-button" }, "Upload and show the size");
  const size = h("div", { class: "status", id: "plan-size", "data-testid": "plan-size" });
  // What the planner estimates from a 5 CPU-second sample (POST /v1/plans?budget_s=5), filled in when it arrives.
  const estimate = h("div", { class: "status", id: "plan-estimate", "data-testid": "plan-estimate" });
  const confirm = h("input", { id: "confirm", type: "checkbox" });
  const confirmRow = h("div", { class: "full", id: "confirm-row", hidden: true },
    h("label", { for: "confirm" }, confirm, " ", h("span", { id: "confirm-text" }, "")));
  const status = h("div", { class: "status", role: "status", id: "submit-status" });
  let obj = null; // the uploaded object of the current file and mesh options, or the object picked
  let plan = null; // the size of the job the form describes now
  const known = new Map(); // object id -> ObjectInfo of the objects offered

  // Objects uploaded before (newest first): one can be gridded again without uploading it.
  api("/v1/objects?limit=500").then((list) => {
    for (const o of list.objects) known.set(o.object_id, o);
    source.append(...list.objects.map((o) => h("option", { value: o.object_id }, `${o.name} (${fmtLib.short(o.object_id)})`)));
  }).catch(() => {}); // the upload path still works

  // The grippers the controller knows (built-ins, then uploads), the default selected; a submit waits for them.
  const grippersReady = api("/v1/grippers?limit=500").then((list) => {
    gripper.replaceChildren(...list.grippers.map((g) => h("option", { value: g.id, selected: g.default },
      g.source === "builtin" ? g.id : `${g.name} (${g.id})`)));
  });

  const fmt = (x) => Math.round(x).toLocaleString("en");
  const showEstimate = (body) => {
    const seq = planSeq;
    estimate.textContent = "Estimating what it finds (a 5 CPU-second sample, filtered and simulated)…";
    api("/v1/plans?budget_s=5", { method: "POST", body }).then((p) => {
      if (seq !== planSeq || !p.estimate) return; // the form changed meanwhile
      const e = p.estimate, f = e.feasible, held = e.held;
      const wall = e.wall_s["2"] ?? Object.values(e.wall_s)[0];
      estimate.textContent = `Estimated: ${fmt(f.estimate)} feasible (95 %: ${fmt(f.lo95)}–${fmt(f.hi95)})` +
        (held ? `, ${fmt(held.estimate)} held (${fmt(held.lo95)}–${fmt(held.hi95)})` : "") +
        `; ${fmt(e.cpu_seconds.filter + (e.cpu_seconds.simulation ?? 0))} CPU-s, about ${fmt(wall)} s on 2 cores, ` +
        `${(e.result_bytes / 1e6).toFixed(1)} MB of results.`;
    }).catch((err) => {
      if (seq === planSeq) estimate.textContent = `No estimate: ${err instanceof ApiError ? err.message : err}`;
    });
  };
  const jobBody = () => ({
    object_id: obj.object_id, chunk_size: Number(chunk.value),
    grid: { step: Number(step.value), so3_level: Number(level.value), gripper: gripper.value },
    simulation: sim.checked ? {} : null });
  let planSeq = 0; // which plan an estimate that arrives belongs to
  const forgetPlan = () => { plan = null; planSeq += 1; size.textContent = ""; estimate.textContent = ""; confirmRow.hidden = true; confirm.checked = false;
    button.textContent = obj ? "Show the size" : "Upload and show the size"; };
  const forgetObject = () => { obj = null; forgetPlan(); };
  [file, format, scale, name].forEach((el) => el.addEventListener("change", forgetObject));
  const meshRows = []; // the upload fields, hidden when an uploaded object is picked
  source.addEventListener("change", () => {
    const picked = Boolean(source.value);
    meshRows.forEach((el) => { el.hidden = picked; });
    file.required = !picked;
    obj = picked ? known.get(source.value) : null;
    forgetPlan();
  });
  const uploadField = (id, label, input, hint) => { const f = field(id, label, input, hint); meshRows.push(...f); return f; };
  [step, level, chunk, gripper, sim].forEach((el) => el.addEventListener("change", forgetPlan));
  const form = h("form", { class: "stack card", id: "submit-form" },
    ...field("object-source", "Object", source, "a new mesh, or one uploaded before"),
    ...uploadField("mesh", "Mesh file", file, "OBJ, STL, PLY, GLB or OFF; metres unless scaled"),
    ...uploadField("format", "Format", format), ...uploadField("scale", "Scale", scale, "multiply coordinates by this to get metres"),
    ...uploadField("name", "Name", name), ...field("step", "Grid step [m]", step, "lattice spacing, 0.001–0.1"),
    ...field("level", "SO(3) level", level), ...field("chunk", "Chunk size [poses]", chunk),
    ...field("gripper", "Gripper", gripper),
    h("label", { for: "simulate" }, "Simulation"), h("span", {}, sim, " ", h("span", { class: "hint" }, "simulate feasible grasps in MuJoCo")),
    h("div", { class: "full" }, size), h("div", { class: "full" }, estimate), confirmRow,
    h("div", { class: "full" }, button), h("div", { class: "full" }, status));

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const f = file.files[0];
    if (!f && !obj) return;
    const ext = f ? f.name.split(".").pop().toLowerCase() : "";
    const fmtName = format.value || ext;
    if (!obj && !FORMATS.includes(fmtName)) { status.className = "alert"; status.textContent = `Unknown mesh format “${ext}”: pick one.`; return; }
    button.disabled = true;
    status.className = "status";
    try {
      await grippersReady;
      if (!obj) {
        status.textContent = "Uploading the mesh…";
        const q = new URLSearchParams({ format: fmtName });
        if (scale.value) q.set("scale", scale.value);
        const objName = name.value || f.name.replace(/\.[^.]+$/, "").replace(/[^A-Za-z0-9_.-]/g, "_").slice(0, 64);
        if (objName) q.set("name", objName);
        obj = await api(`/v1/objects?${q}`, { method: "POST", body: await f.arrayBuffer(),
          headers: { "Content-Type": "application/octet-stream" } });
      }
      if (!plan) {
        status.textContent = `Object ${obj.name} (${obj.object_id}) ready; counting the grid…`;
        plan = await api("/v1/plans", { method: "POST", body: jobBody() });
        size.textContent = `This job: ${plan.poses.toLocaleString("en")} poses in ${plan.chunks.toLocaleString("en")} chunks.`;
        if (plan.confirm_required) {
          document.getElementById("confirm-text").textContent =
            `Start it anyway: more than ${plan.confirm_poses.toLocaleString("en")} poses can take hours.`;
          confirmRow.hidden = false;
        }
        status.textContent = "Check the size, then submit.";
        button.textContent = "Submit the job";
        showEstimate(jobBody());
        return;
      }
      if (plan.confirm_required && !confirm.checked) {
        status.className = "alert";
        status.textContent = "This grid is large: tick the confirmation, or pick a coarser step or a lower level.";
        return;
      }
      status.textContent = "Submitting the job…";
      const job = await api("/v1/jobs", { method: "POST", body: { ...jobBody(), confirm: confirm.checked } });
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
