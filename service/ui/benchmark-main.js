// Standalone shell of the benchmark page (/ui/benchmark.html?reference=<job id>): signed in through the dashboard
// (the token in this tab's session storage), else sent to its sign-in page.
import { setUnauthorizedHandler, token } from "./lib.js";
import { benchmarkPage } from "./pages/benchmark.js";

const back = () => { location.href = "index.html#/login"; };
setUnauthorizedHandler(() => { token.clear(); back(); });
if (!token.get()) back();
else benchmarkPage(document.getElementById("main"), new URLSearchParams(location.search));
