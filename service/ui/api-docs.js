// The API page at /docs: Swagger UI (vendored) over /openapi.json, which needs the bearer token.
// The token is the dashboard's (this tab's sessionStorage, key "graspgrid.token"); it goes out only
// as the Authorization header of this origin's requests. Without one, the page says where to sign in.
"use strict";
window.addEventListener("DOMContentLoaded", () => {
  const token = sessionStorage.getItem("graspgrid.token");
  if (!token) {
    document.getElementById("signin").hidden = false;
    return;
  }
  const sameOrigin = (url) => new URL(url, window.location.href).origin === window.location.origin;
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
});
