// Grasps: up to n diverse held grasps of an uploaded object by the adaptive sampler (POST /v1/grasp-jobs), and a
// grasp job's progress (held so far, simulations, CPU-seconds) and result files (GET /v1/grasp-jobs/<id>).
// Routes: #/grasps (the form), #/grasps/<id> (one job).
import { api, ApiError, bar, download, errorBox, fmt, h, poll, stateBadge } from "../lib.js";

const FILES = ["grasps.h5", "grasps.json", "grasps.npz", "grasps.parquet", "summary.json"];

function field(id, label, input, hint) {
  return [h("label", { for: id }, label, hint ? [h("br"), h("span", { class: "hint" }, hint)] : null), input];
}

export function graspsFormPage(root) {
  const object = h("select", { id: "grasps-object", required: true }, h("option", { value: "" }, "Loading the objects…"));
  const gripper = h("input", { id: "grasps-gripper", type: "text", value: "franka_panda", required: true });
  const n = h("input", { id: "grasps-n", type: "number", min: 1, step: 1, value: 1000, required: true });
  const budget = h("input", { id: "grasps-budget", type: "number", min: 1, step: "any", value: 600, required: true });
  const batch = h("input", { id: "grasps-batch", type: "number", min: 1, max: 4096, step: 1, value: 256, required: true });
  const seed = h("input", { id: "grasps-seed", type: "number", min: 0, step: 1, value: 0 });
  const button = h("button", { type: "submit", id: "grasps-submit" }, "Find grasps");
  const status = h("div", { class: "status", role: "status", id: "grasps-status" });
  const loaded = api("/v1/objects?limit=200").then((r) => {
    const options = r.objects.map((o) => h("option", { value: o.object_id }, `${o.name} · ${fmt.short(o.object_id)}`));
    object.replaceChildren(...(options.length ? options : [h("option", { value: "" }, "No object yet: upload one first")]));
  }).catch((err) => { status.className = "alert"; status.textContent = `Could not list the objects: ${err.message}`; });

  const form = h("form", { class: "stack card", id: "grasps-form" },
    ...field("grasps-object", "Object", object),
    ...field("grasps-gripper", "Gripper", gripper, "a built-in gripper or an uploaded gripper's id"),
    ...field("grasps-n", "Grasps", n, "held grasps wanted: the job stops when it has them"),
    ...field("grasps-budget", "Budget", budget, "CPU-seconds of the workers: the job stops there with what it found"),
    ...field("grasps-batch", "Batch", batch, "poses per batch (one Ray task each, run in order)"),
    ...field("grasps-seed", "Seed", seed),
    h("div", { class: "full" }, button), h("div", { class: "full" }, status));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    await loaded;
    status.className = "status";
    if (!object.value) { status.className = "alert"; status.textContent = "pick an object"; return; }
    button.disabled = true;
    status.textContent = "Submitting (the controller first checks that the gripper can grasp the object)…";
    try {
      const body = { object_id: object.value, gripper: gripper.value, n: Number(n.value), budget_s: Number(budget.value),
        batch: Number(batch.value), seed: Number(seed.value) };
      const job = await api("/v1/grasp-jobs", { method: "POST", body });
      location.hash = `#/grasps/${job.grasp_job_id}`;
    } catch (err) {
      status.className = "alert";
      status.textContent = err instanceof ApiError ? `The controller refused: ${err.message}` : String(err);
    } finally {
      button.disabled = false;
    }
  });
  root.append(h("h1", {}, "Find grasps"), h("p", { class: "hint" },
    "Simulation-guided sampling: each batch is drawn from what the earlier batches taught (local moves around held ",
    "grasps, plus exploration), simulated on the workers, and the result is the most spread-out held grasps under ρ."), form);
  return () => {};
}

export function graspJobPage(root, id) {
  const body = h("div", { id: "grasp-job" });
  root.append(h("h1", {}, "Grasp job ", h("code", {}, fmt.short(id))), body);
  return poll(async () => {
    let j;
    try {
      j = await api(`/v1/grasp-jobs/${id}`);
    } catch (e) {
      body.replaceChildren(errorBox(e));
      return;
    }
    const p = j.progress;
    const rows = [
      ["State", stateBadge(j.state)],
      ["Held grasps", bar(Math.min(p.held, p.n), p.n, "held grasps", "held")],
      ["Simulations", `${fmt.int(p.simulated)} in ${fmt.int(p.batches)} batches of ${fmt.int(p.batch)}`],
      ["CPU-seconds", `${p.cpu_seconds.toFixed(1)} of ${p.budget_s} (${p.held_per_cpu_s ?? "–"} held per CPU-s)`],
      ["Stopped", p.stop || "–"],
    ];
    const table = h("table", { class: "kv" }, rows.map(([k, v]) => h("tr", {}, h("th", {}, k), h("td", {}, v))));
    const parts = [table];
    if (j.error) parts.push(h("div", { class: "alert" }, j.error));
    if (j.state === "succeeded") {
      parts.push(h("p", {}, `${fmt.int(p.result.grasps)} diverse held grasps (precision ${(100 * p.result.precision).toFixed(1)} %)`),
        h("div", { class: "row" }, FILES.map((name) =>
          h("button", { type: "button", class: "secondary", onclick: () => download(`/v1/grasp-jobs/${id}/files/${name}`, name) }, name))));
    }
    body.replaceChildren(...parts);
  });
}
