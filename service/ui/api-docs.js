// The API page at /docs: Swagger UI (vendored) over /openapi.json, which needs the bearer token.
// The token is the dashboard's (this tab's sessionStorage, key "graspgrid.token"); it goes out only
// as the Authorization header of this origin's requests. A tab without one (a new tab, a typed URL:
// sessionStorage is per tab) gets a sign-in form here, checked against /openapi.json before it is kept.
"use strict";
window.addEventListener("DOMContentLoaded", () => {
  const KEY = "graspgrid.token";
  const form = document.getElementById("signin");
  const input = document.getElementById("docs-token");
  const error = document.getElementById("docs-error");
  const signout = document.getElementById("docs-signout");
  const sameOrigin = (url) => new URL(url, window.location.href).origin === window.location.origin;

  function show(token) {
    form.hidden = true;
    signout.hidden = false;
    window.SwaggerUIBundle({
      url: "/openapi.json",
      dom_id: "#swagger-ui",
      deepLinking: false,
      validatorUrl: null,
      requestInterceptor: (req) => {
        if (sameOrigin(req.url)) req.headers.Authorization = `Bearer ${token}`;
        return req;
      },
    });
  }

  signout.addEventListener("click", () => {
    sessionStorage.removeItem(KEY);
    window.location.reload();
  });
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    error.textContent = "Checking the token…";
    try {
      const r = await fetch("/openapi.json", { headers: { Authorization: `Bearer ${input.value}` }, cache: "no-store", credentials: "omit" });
      if (r.status === 401) { error.textContent = "Wrong token: the controller answered 401."; return; }
      if (!r.ok) { error.textContent = `The controller answered ${r.status}.`; return; }
    } catch (err) {
      error.textContent = `Could not reach the controller: ${err.message}`;
      return;
    }
    sessionStorage.setItem(KEY, input.value);
    error.textContent = "";
    show(input.value);
  });

  const token = sessionStorage.getItem(KEY);
  if (token) show(token);
  else { form.hidden = false; input.focus(); }
});
