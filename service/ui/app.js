// graspgrid dashboard: a hash-routed single-page app over the /v1 REST API.
// Routes: #/login, #/jobs, #/jobs/<id>, #/evaluations/<id>, #/submit, #/evaluate[?reference=<job id>], #/grasps[/<id>].
import { api, ApiError, h, setUnauthorizedHandler, token } from "./lib.js";
import { jobsPage } from "./pages/jobs.js";
import { jobPage } from "./pages/job.js";
import { evaluationPage } from "./pages/evaluation.js";
import { submitPage } from "./pages/submit.js";
import { evaluatePage } from "./pages/evaluate.js";
import { graspJobPage, graspsFormPage } from "./pages/grasps.js";

const main = document.getElementById("main");
const logout = document.getElementById("logout");
let cleanup = () => {};
let flash = null; // a message for the login page (why the user is there)

setUnauthorizedHandler(() => {
  token.clear();
  flash = "The controller rejected the stored token (401): sign in again.";
  location.hash = "#/login";
});

logout.addEventListener("click", () => {
  token.clear();
  flash = "Signed out.";
  location.hash = "#/login";
});

function loginPage(root) {
  const input = h("input", { id: "token", type: "password", autocomplete: "off", required: true, minlength: 1,
    "aria-describedby": "token-hint", class: "wide" });
  const msg = h("div", { id: "login-error", role: "alert" });
  if (flash) { msg.className = "alert"; msg.textContent = flash; flash = null; }
  const button = h("button", { type: "submit" }, "Sign in");
  const form = h("form", { class: "stack card narrow", id: "login-form" },
    h("label", { for: "token" }, "Access token"), input,
    h("p", { id: "token-hint", class: "hint full" },
      "The controller's GRASPGRID_TOKEN. It is kept in this tab's session storage only, and sent as ",
      h("span", { class: "mono" }, "Authorization: Bearer"), " with every request."),
    h("div", { class: "full" }, button), h("div", { class: "full" }, msg));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    button.disabled = true;
    msg.className = "status";
    msg.textContent = "Checking the token…";
    try {
      await api("/v1/jobs?limit=1", { tokenOverride: input.value });
      token.set(input.value);
      location.hash = "#/jobs";
    } catch (err) {
      msg.className = "alert";
      msg.textContent = err instanceof ApiError && err.status === 401
        ? "Wrong token: the controller answered 401 (missing or wrong bearer token)."
        : `Could not reach the controller: ${err.message}`;
      input.focus();
    } finally {
      button.disabled = false;
    }
  });
  root.append(h("h1", {}, "Sign in"), form);
  input.focus();
  return () => {};
}

function route() {
  cleanup();
  cleanup = () => {};
  main.replaceChildren();
  const path = (location.hash || "#/jobs").slice(1);
  const [where, query = ""] = path.split("?");
  const [, page, id] = where.split("/");
  const signedIn = Boolean(token.get());
  logout.hidden = !signedIn;
  if (!signedIn && page !== "login") { location.hash = "#/login"; return; }
  const pages = {
    login: () => loginPage(main),
    jobs: () => (id ? jobPage(main, id) : jobsPage(main, new URLSearchParams(query))),
    evaluations: () => (id ? evaluationPage(main, id) : jobsPage(main, new URLSearchParams())),
    submit: () => submitPage(main),
    evaluate: () => evaluatePage(main, new URLSearchParams(query)),
    grasps: () => (id ? graspJobPage(main, id) : graspsFormPage(main)),
  };
  cleanup = (pages[page] || pages.jobs)() || (() => {});
  document.title = `graspgrid · ${page || "jobs"}`;
}

window.addEventListener("hashchange", route);
route();
