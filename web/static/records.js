// The application record's Print button (the pages' policy runs no inline script).
"use strict";

document.getElementById("print")?.addEventListener("click", () => window.print());
