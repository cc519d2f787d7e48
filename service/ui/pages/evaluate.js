// Evaluate: score one of the paper's samplers against a finished grid job (POST /v1/evaluations). The
// reference is picked from the succeeded jobs (its object's name beside the id); parameters are written as
// on the command line (alpha=pi/6 s_min=0) and sent as written, so the evaluation shows them that way;
// ε takes units as the CLI does (10mm, 20 mm-deg, 0.17 rad).
import { api, ApiError, fmt, h, objectNames } from "../lib.js";

// What each sampler takes (the controller checks and names a wrong one); shown as a hint only.
const SAMPLERS = {
  antipodal: "alpha (rad, e.g. pi/6), s_min (m), qmc",
  approach: "alpha, beta (rad), qmc",
  uniform: "qmc (none, sobol or halton)",
  zhou: "spacing (m), qmc",
};

function field(id, label, input, hint) {
  return [h("label", { for: id }, label, hint ? [h("br"), h("span", { class: "hint" }, hint)] : null), input];
}

// "alpha=pi/6, s_min=0" -> {alpha: "pi/6", s_min: "0"}; an entry without "=" is an error naming it.
export function parseParams(text) {
  const out = {};
  for (const part of text.split(/[\s,;]+/).filter(Boolean)) {
    const i = part.indexOf("=");
    if (i <= 0 || i === part.length - 1) throw new Error(`parameter “${part}” is not name=value`);
    out[part.slice(0, i)] = part.slice(i + 1);
  }
  return out;
}

export function evaluatePage(root, query) {
  const reference = h("select", { id: "eval-reference", required: true }, h("option", { value: "" }, "Loading the finished jobs…"));
  const sampler = h("select", { id: "eval-sampler" }, Object.keys(SAMPLERS).map((s) => h("option", { value: s, selected: s === "antipodal" }, s)));
  const params = h("input", { id: "eval-params", type: "text", value: "alpha=pi/6", placeholder: "alpha=pi/6 s_min=0", class: "wide" });
  const paramsHint = h("span", { class: "hint", id: "eval-params-hint" });
  const n = h("input", { id: "eval-n", type: "number", min: 1, max: 10000000, step: 1, value: 1000, required: true });
  const chunk = h("input", { id: "eval-chunk", type: "number", min: 1, max: 1000000, step: 1, value: 1000, required: true });
  const eps = h("input", { id: "eval-eps", type: "text", placeholder: "from the reference (1x, 2x its resolution)", class: "wide" });
  const seed = h("input", { id: "eval-seed", type: "number", min: 0, step: 1, value: 0 });
  const button = h("button", { type: "submit", id: "eval-submit" }, "Submit the evaluation");
  const status = h("div", { class: "status", role: "status", id: "eval-status" });
  const showHint = () => { paramsHint.textContent = `${sampler.value} takes: ${SAMPLERS[sampler.value]}`; };
  sampler.addEventListener("change", showHint);
  showHint();

  const wanted = query.get("reference");
  const loaded = api("/v1/jobs?state=succeeded&limit=200").then(async (r) => {
    const names = await objectNames(r.jobs.map((j) => j.object_id));
    const options = r.jobs.map((j) => {
      const g = j.spec.grid || {};
      const label = `${fmt.short(j.job_id)} · ${names.get(j.object_id) || fmt.short(j.object_id)} · step ${g.step} m, L = ${g.so3_level}` +
        `, ${g.gripper_name || g.gripper}, ${fmt.int(j.poses.succeeded)} successes${j.spec.simulation ? "" : " (not simulated)"}`;
      return h("option", { value: j.job_id, selected: j.job_id === wanted }, label);
    });
    reference.replaceChildren(...(options.length ? options : [h("option", { value: "" }, "No finished grid job yet: submit one first")]));
  }).catch((err) => { status.className = "alert"; status.textContent = `Could not list the jobs: ${err.message}`; });

  const form = h("form", { class: "stack card", id: "evaluate-form" },
    ...field("eval-reference", "Reference job", reference, "a succeeded grid job: the dense reference"),
    ...field("eval-sampler", "Sampler", sampler),
    h("label", { for: "eval-params" }, "Parameters", h("br"), paramsHint), params,
    ...field("eval-n", "Samples", n, "feasible samples to draw (the budget)"),
    ...field("eval-chunk", "Samples per chunk", chunk, "one Ray task each"),
    ...field("eval-eps", "cov1 radii ε", eps, "optional: 10mm 20mm, 20 mm-deg or 0.17 (rad)"),
    ...field("eval-seed", "Seed", seed),
    h("div", { class: "full" }, button), h("div", { class: "full" }, status));

  form.addEventListener("input", () => { // an edit clears the last refusal
    if (status.className === "alert") { status.className = "status"; status.textContent = ""; }
  });
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    status.className = "status";
    let body;
    try {
      await loaded;
      if (!reference.value) throw new Error("pick a finished reference job");
      body = { reference_job_id: reference.value, sampler: sampler.value, params: parseParams(params.value),
        n: Number(n.value), chunk_samples: Number(chunk.value), seed: Number(seed.value) };
      const radii = eps.value.split(/\s*,\s*|\s+(?=[0-9.])/).map((x) => x.trim()).filter(Boolean);
      if (radii.length) body.eps = radii;
    } catch (err) {
      status.className = "alert";
      status.textContent = String(err.message || err);
      return;
    }
    button.disabled = true;
    status.textContent = "Submitting the evaluation…";
    try {
      const ev = await api("/v1/evaluations", { method: "POST", body });
      location.hash = `#/evaluations/${ev.evaluation_id}`;
    } catch (err) {
      status.className = "alert";
      status.textContent = err instanceof ApiError ? `The controller refused: ${err.message}` : String(err);
    } finally {
      button.disabled = false;
    }
  });
  root.append(h("h1", {}, "Evaluate a sampler"), h("p", { class: "hint" },
    "Draws feasible samples with one of the paper's samplers, simulates them, and scores them against the reference: ",
    "cov1 per ε, precision, coverage curves and the missed reference grasps."), form);
  return () => {};
}
