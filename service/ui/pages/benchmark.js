// The benchmark page of one reference job: upload a grasp set and score it (POST /v1/grasp-sets, POST /v1/benchmarks),
// and every scored set and sampler evaluation of that reference side by side (table + each set's coverage PNG).
// benchmarkPage(root, params) follows the pages' contract (returns its cleanup); params: URLSearchParams with `reference`.
import { api, bar, errorBox, fmt, h, objectLabel, objectNames, poll, stateBadge } from "../lib.js";
import { grasp3d } from "./view3d.js";

const FORMATS = ["", "acronym_h5", "graspgen", "npz", "parquet", "npy", "graspnet", "contact_graspnet"];
const num = (v, digits = 3) => (v === null || v === undefined ? "–" : Number(v).toFixed(digits));
const pct = (v) => (v === null || v === undefined ? "–" : `${(100 * v).toFixed(1)} %`);

// One table row per benchmark / evaluation, normalised: label, kind, grasps, feasible share, precision, cov1 {ε}, cov3,
// robust cov1 {ε}, CPU-s, state, progress.
function benchmarkRow(b) {
  const r = b.result || {};
  return { id: b.benchmark_id, kind: "grasp set", label: b.name || b.grasp_set, state: b.state, chunks: b.chunks, objectId: b.object_id,
    grasps: b.grasps.total, feasible: r.feasible_share, precision: r.precision, cov1: r.cov1 || {}, cov3: r.cov3,
    robust: r.robust_cov1 || {}, cpu: r.cpu_seconds, plot: b.state === "succeeded" ? `/v1/benchmarks/${b.benchmark_id}/plot` : null };
}

function evaluationRow(e) {
  const r = e.result || {};
  return { id: e.evaluation_id, kind: "sampler", label: e.sampler, state: e.state, chunks: e.chunks,
    grasps: e.samples.drawn, feasible: e.samples.candidates ? e.samples.drawn / e.samples.candidates : null,
    precision: r.precision, cov1: r.cov1 || {}, cov3: null, robust: r.robust_coverage || {}, cpu: e.cpu_seconds,
    plot: e.state === "succeeded" ? `/v1/evaluations/${e.evaluation_id}/plot` : null, href: `#/evaluations/${e.evaluation_id}` };
}

function table(rows) {
  const keys = [...new Set(rows.flatMap((r) => Object.keys(r.cov1)))].sort((a, b) => Number(a) - Number(b));
  const head = ["entry", "kind", "state", "grasps", "feasible", "precision", ...keys.map((k) => `cov1 ε=${Number(k).toPrecision(3)}`),
    "cov3", ...keys.map((k) => `robust cov1 ε=${Number(k).toPrecision(3)}`), "CPU-s"];
  const body = rows.map((r) => h("tr", { dataset: { testid: "benchmark-row", kind: r.kind } },
    h("td", {}, r.href ? h("a", { href: r.href }, r.label) : r.label, " ", h("span", { class: "mono muted" }, fmt.short(r.id))),
    h("td", {}, r.kind),
    h("td", {}, r.state === "succeeded" ? stateBadge(r.state) : [stateBadge(r.state), bar(r.chunks.done, r.chunks.total, "chunks")]),
    h("td", { class: "num" }, fmt.int(r.grasps)), h("td", { class: "num" }, pct(r.feasible)),
    h("td", { class: "num", dataset: { testid: "precision" } }, num(r.precision)),
    keys.map((k) => h("td", { class: "num" }, num(r.cov1[k]))), h("td", { class: "num" }, num(r.cov3)),
    keys.map((k) => h("td", { class: "num" }, num(r.robust[k]))), h("td", { class: "num" }, r.cpu === undefined ? "–" : fmt.secs(r.cpu))));
  return h("div", { class: "scroll-x" }, h("table", { dataset: { testid: "benchmark-table" } },
    h("caption", { class: "muted" }, "Precision: successes / grasps (infeasible grasps are failures); cov1 of the feasible grasps; ε in rad of ρ"),
    h("thead", {}, h("tr", {}, head.map((x) => h("th", { scope: "col" }, x)))),
    h("tbody", {}, body.length ? body : h("tr", {}, h("td", { colspan: head.length, class: "muted" }, "nothing scored against this reference yet")))));
}

async function plotImage(path, alt) {
  const r = await api(path, { raw: true });
  return h("img", { class: "plot", src: URL.createObjectURL(await r.blob()), alt }); // img-src blob: (the image needs the token)
}

function uploadForm(reference, status) {
  const file = h("input", { id: "gs-file", type: "file", required: true });
  const format = h("select", { id: "gs-format" }, FORMATS.map((f) => h("option", { value: f }, f || "detect from the file")));
  const name = h("input", { id: "gs-name", type: "text", maxlength: 128, placeholder: "e.g. my-model-v2" });
  const gripper = h("input", { id: "gs-gripper", type: "text", maxlength: 64, placeholder: "the reference's gripper (default)" });
  const button = h("button", { type: "submit" }, "Upload and score");
  const form = h("form", { class: "stack card", id: "grasp-set-form" },
    h("label", { for: "gs-file" }, "Grasp set file"), file, h("label", { for: "gs-format" }, "Format"), format,
    h("label", { for: "gs-name" }, "Name"), name, h("label", { for: "gs-gripper" }, "Gripper"), gripper,
    h("div", { class: "full" }, button), h("div", { class: "full" }, status));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    if (!file.files.length) return;
    button.disabled = true;
    status.className = "status";
    status.textContent = "Uploading…";
    try {
      const q = new URLSearchParams();
      if (format.value) q.set("format", format.value);
      q.set("name", name.value || file.files[0].name.replace(/\.[^.]*$/, ""));
      if (gripper.value) q.set("gripper", gripper.value);
      const gs = await api(`/v1/grasp-sets?${q}`, { method: "POST", body: file.files[0], headers: { "Content-Type": "application/octet-stream" } });
      status.textContent = `Stored ${fmt.int(gs.grasps)} grasps (${gs.format}) as ${gs.id}; submitting the benchmark…`;
      const b = await api("/v1/benchmarks", { method: "POST", body: { reference_job: reference, grasp_set: gs.id } });
      status.textContent = `Benchmark ${fmt.short(b.benchmark_id)} queued: it appears below.`;
    } catch (err) {
      status.replaceChildren(errorBox(err));
    } finally {
      button.disabled = false;
    }
  });
  return form;
}

// No (valid) ?reference=: the succeeded grid jobs to benchmark against, newest first (the nav's entry to this page).
function referencePicker(root, given) {
  const box = h("section", { class: "card", "aria-label": "references", dataset: { testid: "reference-picker" } }, "Loading the finished jobs…");
  if (given) root.append(h("p", { class: "alert" }, `${given} is not a job id (32 hex digits).`));
  root.append(h("p", {}, "Choose the reference: a succeeded grid job. Grasp sets and built-in samplers are scored against its successes."), box);
  api("/v1/jobs?state=succeeded&limit=100").then(async ({ jobs }) => {
    await objectNames(jobs.map((j) => j.object_id));
    box.replaceChildren(jobs.length
      ? h("ul", {}, jobs.map((j) => h("li", {}, h("a", { href: `benchmark.html?reference=${j.job_id}` }, h("span", { class: "mono" }, j.job_id)),
        " · ", objectLabel(j.object_id), ` · step ${j.spec.grid.step} m, SO(3) level ${j.spec.grid.so3_level}, `,
        `${fmt.int(j.poses.succeeded)} successes`)))
      : h("p", { class: "muted" }, "No succeeded grid job yet: submit one first."));
  }).catch((err) => box.replaceChildren(errorBox(err)));
  return () => {};
}

export function benchmarkPage(root, params) {
  const reference = params.get("reference") || "";
  root.append(h("h1", {}, "Benchmark ", h("span", { class: "mono" }, reference || "(no reference)")));
  if (!/^[0-9a-f]{32}$/.test(reference)) return referencePicker(root, reference);
  const problem = h("div");
  const tableBox = h("section", { "aria-label": "scored sets", class: "card" });
  const plots = h("section", { "aria-label": "coverage plots" });
  root.append(h("p", {}, h("a", { href: `index.html#/jobs/${reference}` }, "reference job"), " · ",
    h("a", { href: `index.html#/evaluate?reference=${reference}` }, "evaluate a built-in sampler")),
  uploadForm(reference, h("div", { role: "status" })), problem, tableBox, plots);
  const shown = new Set();
  // 3D: one benchmark at a time, chosen in a list of the succeeded ones: its missed reference grasps, or its own grasps
  // (green held the object, red failed in simulation, blue infeasible: in collision or nothing between the fingers).
  const pick = h("select", { id: "bench-3d" });
  const view = h("section", { "aria-label": "3D view" });
  plots.before(h("div", { class: "card" }, h("label", { for: "bench-3d" }, "3D view of "), pick), view);
  let panel = null;
  const listed = new Set();
  function show(r) {
    if (panel) panel.dispose();
    panel = grasp3d({ objectId: r.objectId, what: `${r.label}: missed reference grasps`,
      options: [{ name: "grasps", label: "Show the set's grasps instead (red: failed, blue: infeasible)", checked: false }],
      graspsUrl: (n, o) => `/v1/benchmarks/${r.id}/grasps?limit=${n}&which=${o.grasps ? "grasps" : "missed"}` });
    view.replaceChildren(panel.el);
    panel.load();
  }
  const byId = new Map();
  pick.addEventListener("change", () => byId.has(pick.value) && show(byId.get(pick.value)));
  const stop = poll(async () => {
    let rows;
    try {
      const [b, e] = await Promise.all([api(`/v1/benchmarks?reference_job=${reference}&limit=200`), api("/v1/evaluations?limit=500")]);
      rows = [...b.benchmarks.map(benchmarkRow), ...e.evaluations.filter((x) => x.reference_job_id === reference).map(evaluationRow)];
    } catch (err) { problem.replaceChildren(errorBox(err)); return; }
    problem.replaceChildren();
    tableBox.replaceChildren(h("h2", {}, "Scored against this reference"), table(rows));
    for (const r of rows.filter((x) => x.kind === "grasp set" && x.state === "succeeded" && !listed.has(x.id))) {
      listed.add(r.id);
      byId.set(r.id, r);
      pick.append(h("option", { value: r.id }, `${r.label} (${fmt.short(r.id)})`));
      if (!panel) { pick.value = r.id; show(r); }
    }
    for (const r of rows.filter((x) => x.plot && !shown.has(x.id))) {
      shown.add(r.id);
      const fig = h("figure", { class: "card", dataset: { testid: "benchmark-plot" } }, h("figcaption", {}, `${r.label} (${r.kind})`));
      plots.append(fig);
      plotImage(r.plot, `coverage and precision of ${r.label} against the number of grasps`)
        .then((img) => fig.append(img)).catch((err) => fig.append(errorBox(err)));
    }
  }, 2000);
  return () => { stop(); if (panel) panel.dispose(); };
}
