// Jobs and evaluations, live: progress of chunks and poses, throughput, ETA, states and errors. Objects are
// shown by their upload's name beside the id; sampler parameters as the user wrote them (π/6).
import { api, bar, errorBox, fmt, h, objectLabel, objectNames, paramText, poll, stateBadge } from "../lib.js";

function jobRow(j, highlight) {
  const p = j.poses;
  return h("tr", { class: j.job_id === highlight ? "new" : undefined, dataset: { jobId: j.job_id } },
    h("td", {}, h("a", { href: `#/jobs/${j.job_id}`, class: "mono" }, fmt.short(j.job_id))),
    h("td", {}, objectLabel(j.object_id)),
    h("td", {}, stateBadge(j.state)),
    h("td", {}, bar(j.chunks.done, j.chunks.total, `chunks of job ${fmt.short(j.job_id)}`, "job-progress")),
    h("td", {}, bar(p.enumerated, p.total, `poses enumerated, job ${fmt.short(j.job_id)}`)),
    h("td", { class: "num" }, fmt.int(p.feasible)),
    h("td", {}, j.spec.simulation ? bar(p.simulated, p.feasible, `feasible poses simulated, job ${fmt.short(j.job_id)}`)
      : h("span", { class: "muted" }, "off")),
    h("td", { class: "num", dataset: { testid: "succeeded" } }, fmt.int(p.succeeded)),
    h("td", { class: "num" }, fmt.rate(j.throughput)),
    h("td", { class: "num" }, fmt.secs(j.eta_s)),
    h("td", { class: j.error ? "error" : undefined }, j.error || (j.chunks.failed ? `${j.chunks.failed} chunk(s) failed` : "")));
}

function evaluationRow(e) {
  const s = e.samples;
  const cov = e.result ? Object.entries(e.result.cov1).map(([k, v]) => `${Number(k).toFixed(3)}: ${v === null ? "–" : v.toFixed(3)}`).join(", ") : "";
  return h("tr", { dataset: { evaluationId: e.evaluation_id } },
    h("td", {}, h("a", { href: `#/evaluations/${e.evaluation_id}`, class: "mono" }, fmt.short(e.evaluation_id))),
    h("td", {}, h("span", { dataset: { testid: "sampler" } }, e.sampler), h("br"),
      h("span", { class: "muted", dataset: { testid: "params" } }, paramText(e.params, (e.spec.evaluation || {}).param_labels))),
    h("td", {}, objectLabel(e.object_id)),
    h("td", {}, h("a", { href: `#/jobs/${e.reference_job_id}`, class: "mono" }, fmt.short(e.reference_job_id))),
    h("td", {}, stateBadge(e.state)),
    h("td", {}, bar(e.chunks.done, e.chunks.total, `chunks of evaluation ${fmt.short(e.evaluation_id)}`, "evaluation-progress")),
    h("td", {}, bar(s.drawn, s.budget, `samples drawn, evaluation ${fmt.short(e.evaluation_id)}`)),
    h("td", { class: "num" }, fmt.int(s.simulated)),
    h("td", { class: "num" }, fmt.int(s.succeeded)),
    h("td", {}, cov),
    h("td", { class: e.error ? "error" : undefined }, e.error || ""));
}

const JOB_HEAD = ["Job", "Object", "State", "Chunks", "Poses enumerated", "Feasible", "Simulated", "Succeeded",
  "Throughput (poses)", "ETA", "Error"];
const EVAL_HEAD = ["Evaluation", "Sampler", "Object", "Reference", "State", "Chunks", "Samples drawn", "Simulated", "Succeeded",
  "cov1 (ε rad: value)", "Error"];

function table(caption, head, rows, empty) {
  return h("table", {},
    h("caption", { class: "muted" }, caption),
    h("thead", {}, h("tr", {}, head.map((t) => h("th", { scope: "col" }, t)))),
    h("tbody", {}, rows.length ? rows : h("tr", {}, h("td", { colspan: head.length, class: "muted" }, empty))));
}

export function jobsPage(root, query) {
  const highlight = query.get("new");
  const jobs = h("section", { "aria-labelledby": "jobs-h", id: "jobs" });
  const evals = h("section", { "aria-labelledby": "evals-h", id: "evaluations" });
  const problem = h("div", { "aria-live": "polite" });
  root.append(h("h1", { id: "jobs-h" }, "Jobs"), problem, jobs, h("h2", { id: "evals-h" }, "Evaluations"), evals);
  return poll(async () => {
    try {
      const [j, e] = await Promise.all([api("/v1/jobs?limit=100"), api("/v1/evaluations?limit=100")]);
      await objectNames([...j.jobs, ...e.evaluations].map((x) => x.object_id));
      jobs.replaceChildren(table("Grid jobs, newest first; updated every 1.5 s", JOB_HEAD,
        j.jobs.map((x) => jobRow(x, highlight)), "No jobs yet: submit one."));
      evals.replaceChildren(table("Sampler evaluations against a finished grid job", EVAL_HEAD,
        e.evaluations.map(evaluationRow), "No evaluations yet."));
      problem.replaceChildren();
    } catch (err) {
      problem.replaceChildren(errorBox(err));
    }
  });
}
