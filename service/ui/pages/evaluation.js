// One sampler evaluation: progress, final figures, its coverage curves (PNG) and missed grasps in 3D.
import { api, bar, download, errorBox, fmt, h, objectLabel, objectNames, paramText, poll, stateBadge } from "../lib.js";
import { grasp3d } from "./view3d.js";

function summary(e) {
  const s = e.samples;
  const ev = e.spec.evaluation || {};
  const eps = (ev.eps || []).map((x) => `${Number(x).toPrecision(4)} rad`).join(", ");
  const kv = [["State", stateBadge(e.state)],
    ["Sampler", h("span", { dataset: { testid: "sampler" } }, e.sampler, ": ",
      h("span", { dataset: { testid: "params" } }, paramText(e.params, ev.param_labels)))],
    ["Budget", `${fmt.int(s.budget)} feasible samples, seed ${ev.seed ?? 0}`],
    ["cov1 radii ε", eps ? [eps, ev.eps_source ? h("span", { class: "hint" }, ` (${ev.eps_source})`) : null] : "–"],
    ["Reference job", h("a", { href: `#/jobs/${e.reference_job_id}`, class: "mono" }, e.reference_job_id)],
    ["Object", objectLabel(e.object_id, { full: true })], ["CPU-seconds", fmt.secs(e.cpu_seconds)],
    ["Candidates drawn", fmt.int(s.candidates)], ["Simulated", fmt.int(s.simulated)], ["Succeeded", fmt.int(s.succeeded)],
    ["Created", fmt.time(e.created_at)], ["Finished", fmt.time(e.finished_at)]];
  return h("div", { class: "grid2" },
    h("div", { class: "card" }, h("dl", { class: "kv" }, kv.map(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]))),
    h("div", { class: "card" },
      h("div", {}, "Chunks"), bar(e.chunks.done, e.chunks.total, "evaluation chunks", "evaluation-progress"),
      h("div", {}, "Feasible samples drawn"), bar(s.drawn, s.budget, "samples drawn"),
      e.error ? h("p", { class: "error" }, e.error) : null,
      e.errors.length ? h("ul", {}, e.errors.map((x) => h("li", { class: "mono" }, `chunk ${x.chunk} (${x.state}, ${x.attempts} attempts): ${x.error}`))) : null));
}

function result(r) {
  const rows = [...Object.entries(r.cov1).map(([eps, v]) => [`cov1 at ε = ${Number(eps).toFixed(4)} rad`, v]),
    ...Object.entries(r.robust_coverage || {}).map(([eps, v]) => [`robust coverage at ε = ${Number(eps).toFixed(4)} rad`, v]),
    ["precision (simulated)", r.precision], ["grid precision", r.grid_precision]];
  return h("table", { dataset: { testid: "evaluation-result" } }, h("caption", { class: "muted" },
    `Final figures: ${fmt.int(r.samples)} samples against ${fmt.int(r.references)} reference grasps, ${fmt.secs(r.cpu_seconds)} CPU`),
  h("tbody", {}, rows.map(([k, v]) => h("tr", {}, h("th", { scope: "row" }, k),
    h("td", { class: "num" }, v === null || v === undefined ? "–" : v.toFixed(4))))));
}

async function plot(el, id) {
  const r = await api(`/v1/evaluations/${id}/plot`, { raw: true });
  const url = URL.createObjectURL(await r.blob()); // img-src blob: (the image needs the token, a plain src could not send it)
  el.replaceChildren(h("h2", { id: "plot-h" }, "Coverage curves"),
    h("img", { class: "plot", src: url, alt: "Coverage (cov1) against the number of samples and against CPU-seconds, one curve per ε" }));
}

export function evaluationPage(root, id) {
  const problem = h("div");
  const top = h("section", { "aria-label": "overview" });
  const res = h("section", { "aria-label": "result" });
  const fig = h("section", { "aria-labelledby": "plot-h", class: "card" });
  const dl = h("section", { class: "card" });
  root.append(h("h1", {}, "Evaluation ", h("span", { class: "mono" }, id)), problem, top, res);
  let panel = null;
  let done = false;
  const stop = poll(async () => {
    if (done) return;
    let e;
    try { e = await api(`/v1/evaluations/${id}`); } catch (err) { problem.replaceChildren(errorBox(err)); return; }
    problem.replaceChildren();
    await objectNames([e.object_id]);
    top.replaceChildren(summary(e));
    if (e.state !== "succeeded") { done = !["queued", "running"].includes(e.state); return; }
    done = true;
    res.replaceChildren(result(e.result));
    root.append(fig);
    plot(fig, id).catch((err) => fig.replaceChildren(errorBox(err)));
    panel = grasp3d({ objectId: e.object_id, what: "missed reference grasps",
      options: [{ name: "samples", label: "Show the samples instead", checked: false }],
      graspsUrl: (n, o) => `/v1/evaluations/${id}/grasps?limit=${n}&which=${o.samples ? "samples" : "missed"}` });
    root.append(panel.el, dl);
    panel.load();
    dl.replaceChildren(h("h2", {}, "Downloads"), h("div", { class: "downloads" },
      [["curves", "curves.json"], ["plot", "coverage.png"], ["missed", "missed.parquet"]].map(([k, name]) =>
        h("button", { type: "button", class: "secondary", onclick: () => download(`/v1/evaluations/${id}/${k}`, name) }, name))));
  });
  return () => { stop(); panel && panel.dispose(); };
}
