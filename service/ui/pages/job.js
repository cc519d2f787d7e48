// One grid job: progress, per-outcome counts, attempts and retries, chunk errors, downloads, 3D view.
// The simulation spec shows as a one-line summary (what differs from the default spec) with the full spec
// in a collapsible block, so a long spec never widens the page.
import { api, bar, download, errorBox, fmt, h, objectLabel, objectNames, poll, stateBadge } from "../lib.js";
import { grasp3d } from "./view3d.js";

let defaultSim = null; // GET /v1/simulation/default, once per page load
const SIM_IGNORED = new Set(["gripper", "gripper_hash", "version"]); // the gripper is the grid's; version is the format's

// [[field, value, default]] of the spec's settings that differ from the default spec (nested ones as a.b).
export function simulationDiff(sim, def, prefix = "") {
  const out = [];
  for (const [k, v] of Object.entries(sim)) {
    if (!prefix && SIM_IGNORED.has(k)) continue;
    const d = def ? def[k] : undefined;
    if (v && typeof v === "object" && !Array.isArray(v) && d && typeof d === "object") out.push(...simulationDiff(v, d, `${prefix}${k}.`));
    else if (JSON.stringify(v) !== JSON.stringify(d)) out.push([prefix + k, v, d]);
  }
  return out;
}

function simulationView(sim, def) {
  if (!sim) return h("span", { dataset: { testid: "sim-summary" } }, "off (filter only)");
  const diff = def ? simulationDiff(sim, def) : null;
  const show = (v) => (v === undefined ? "none" : JSON.stringify(v));
  let text;
  if (diff === null) text = "on";
  else if (!diff.length) text = "on, default spec";
  else {
    text = `on, ${diff.length} setting${diff.length > 1 ? "s" : ""} differ from the default: ` +
      diff.slice(0, 4).map(([k, v, d]) => `${k} ${show(v)} (default ${show(d)})`).join(", ") + (diff.length > 4 ? `, +${diff.length - 4} more` : "");
  }
  return [h("span", { dataset: { testid: "sim-summary" } }, text, sim.gripper ? `; gripper ${sim.gripper}` : ""),
    h("details", { class: "spec", dataset: { testid: "sim-details" } }, h("summary", {}, "Full simulation spec"),
      h("pre", { class: "spec" }, JSON.stringify(sim, null, 2)))];
}

let routesCache = null;
// The API's route paths (from its OpenAPI schema), to offer only the downloads this controller has.
async function apiRoutes() {
  if (!routesCache) {
    try { routesCache = new Set(Object.keys((await api("/openapi.json")).paths || {})); } catch { routesCache = new Set(); }
  }
  return routesCache;
}

function kv(pairs) {
  return h("dl", { class: "kv" }, pairs.map(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]));
}

function overview(j) {
  const g = j.spec.grid || {};
  const sim = j.spec.simulation;
  return h("div", { class: "grid2" },
    h("div", { class: "card" }, kv([
      ["State", [stateBadge(j.state), j.cancel_requested ? " (cancel requested)" : ""]],
      ["Object", objectLabel(j.object_id, { full: true })],
      ["Grid", `step ${g.step} m, SO(3) level ${g.so3_level}, chunks of ${fmt.int(g.chunk_size)} poses, ${g.gripper_name || g.gripper}`],
      ["Simulation", simulationView(sim, defaultSim)],
      ["Created", fmt.time(j.created_at)], ["Started", fmt.time(j.started_at)], ["Finished", fmt.time(j.finished_at)],
      ["Throughput", `${fmt.rate(j.throughput)} poses`], ["ETA", fmt.secs(j.eta_s)],
    ])),
    h("div", { class: "card" },
      h("div", {}, "Chunks"), bar(j.chunks.done, j.chunks.total, "chunks committed", "job-progress"),
      h("div", {}, "Poses enumerated"), bar(j.poses.enumerated, j.poses.total, "poses enumerated"),
      sim ? [h("div", {}, "Feasible poses simulated"), bar(j.poses.simulated, j.poses.feasible, "feasible poses simulated")] : null,
      j.error ? h("p", { class: "error" }, j.error) : null));
}

function outcomes(j) {
  const p = j.poses;
  const rows = [["Poses in the grid", p.total], ["Enumerated (committed chunks)", p.enumerated], ["Collision", p.collision],
    ["Empty (nothing between the pads)", p.empty], ["Feasible", p.feasible], ["Simulated", p.simulated],
    ["Succeeded (held after shaking)", p.succeeded], ["Failed in simulation", p.simulated - p.succeeded],
    ["Rows in the results", j.rows]];
  const a = j.attempts || {};
  return h("div", { class: "grid2" },
    h("table", {}, h("caption", { class: "muted" }, "Per-outcome counts"),
      h("tbody", {}, rows.map(([k, v]) => h("tr", {}, h("th", { scope: "row" }, k), h("td", { class: "num" }, fmt.int(v)))))),
    h("table", {}, h("caption", { class: "muted" }, "Attempts and retries (Ray retries + controller resubmissions)"),
      h("tbody", {}, Object.entries(a).map(([k, v]) =>
        h("tr", {}, h("th", { scope: "row" }, k.replaceAll("_", " ")), h("td", { class: "num" }, fmt.int(v)))))));
}

function errorsTable(errors) {
  if (!errors.length) return h("p", { class: "muted" }, "No chunk errors.");
  return h("table", {}, h("caption", { class: "muted" }, "Chunk errors (failed first)"),
    h("thead", {}, h("tr", {}, ["Chunk", "State", "Attempts", "Error"].map((t) => h("th", { scope: "col" }, t)))),
    h("tbody", {}, errors.map((e) => h("tr", {}, h("td", { class: "num" }, e.chunk), h("td", {}, e.state),
      h("td", { class: "num" }, e.attempts), h("td", { class: "mono" }, e.error || "")))));
}

async function downloads(el, j) {
  const id = j.job_id;
  const routes = await apiRoutes();
  const buttons = [h("button", { type: "button", class: "secondary", onclick: () => download(`/v1/jobs/${id}/results`, `manifest-${id}.json`) },
    "Manifest (JSON)")];
  if (routes.has("/v1/jobs/{job_id}/export")) {
    buttons.push(h("button", { type: "button", class: "secondary",
      onclick: () => download(`/v1/jobs/${id}/export`, `export-${id}`).catch((e) => el.append(errorBox(e))) }, "Export"));
  }
  buttons.push(h("button", { type: "button", class: "secondary",
    onclick: () => download(`/v1/jobs/${id}/grasps?limit=20000&successes_only=false`, `grasps-${id}.json`) }, "Grasps (JSON, ≤ 20,000)"));
  for (const f of ["stl", "obj", "glb"]) {
    buttons.push(h("button", { type: "button", class: "secondary", dataset: { testid: `mesh-${f}` },
      onclick: () => download(`/v1/objects/${j.object_id}/mesh?format=${f}`, `${j.object_id}.${f}`).catch((e) => el.append(errorBox(e))) },
    `Object mesh (${f.toUpperCase()})`));
  }
  const m = await api(`/v1/jobs/${id}/results?limit=200`);
  const chunks = m.chunks.map((c) => h("button", { type: "button", class: "secondary",
    onclick: () => download(`/v1/jobs/${id}/chunks/${c.chunk}`, `chunk-${String(c.chunk).padStart(8, "0")}.parquet`),
    "aria-label": `chunk ${c.chunk} Parquet file, ${c.rows} rows` }, `chunk ${c.chunk} (${fmt.int(c.rows)} rows)`));
  el.replaceChildren(h("h2", { id: "dl-h" }, "Downloads"), h("div", { class: "downloads" }, buttons),
    h("h3", {}, `Chunk files (${fmt.int(m.chunks_committed)} committed${m.chunks_committed > 200 ? ", first 200 listed" : ""})`),
    h("p", { class: "hint" }, "Store ", h("span", { class: "mono" }, m.store), ", dataset ", h("span", { class: "mono" }, m.dataset),
      " (Hive-partitioned Parquet: read it with pyarrow.dataset, DuckDB or pandas)"),
    h("div", { class: "downloads" }, chunks));
}

export function jobPage(root, id) {
  const head = h("h1", {}, "Job ", h("span", { class: "mono" }, id));
  const evaluate = h("p", { hidden: true }, h("a", { href: `#/evaluate?reference=${id}`, id: "evaluate-link" },
    "Evaluate a sampler against this job"), " · ",
  h("a", { href: `benchmark.html?reference=${id}`, id: "benchmark-link" }, "Benchmark grasp sets against this job"));
  const problem = h("div");
  const over = h("section", { "aria-label": "overview" });
  const out = h("section", { "aria-label": "outcomes" });
  const errs = h("section", { "aria-labelledby": "err-h" });
  const dl = h("section", { "aria-labelledby": "dl-h", class: "card" });
  root.append(head, evaluate, problem, over, out);
  let panel = null;
  let lastState = null;
  const stop = poll(async () => {
    let j;
    try { j = await api(`/v1/jobs/${id}`); } catch (e) { problem.replaceChildren(errorBox(e)); return; }
    problem.replaceChildren();
    if (!defaultSim && j.spec.simulation) defaultSim = await api("/v1/simulation/default").catch(() => null);
    await objectNames([j.object_id]);
    const open = over.querySelector("details[open]") !== null; // keep the full spec open across polls
    over.replaceChildren(overview(j));
    if (open) over.querySelector("details").open = true;
    out.replaceChildren(outcomes(j));
    errs.replaceChildren(h("h2", { id: "err-h" }, "Errors per chunk"), errorsTable(j.errors));
    if (!panel) {
      panel = grasp3d({ objectId: j.object_id, what: "grasps",
        options: [{ name: "successes_only", label: "Successful grasps only", checked: Boolean(j.spec.simulation) }],
        graspsUrl: (n, o) => `/v1/jobs/${id}/grasps?limit=${n}&successes_only=${o.successes_only}` });
      root.append(panel.el, errs, dl);
      panel.load();
    }
    const finished = !["queued", "running"].includes(j.state);
    evaluate.hidden = j.state !== "succeeded";
    if (j.state !== lastState) {
      if (lastState !== null && finished) panel.load(); // the last chunks' grasps
      downloads(dl, j).catch((e) => dl.replaceChildren(errorBox(e)));
      lastState = j.state;
    }
  });
  return () => { stop(); panel && panel.dispose(); };
}
