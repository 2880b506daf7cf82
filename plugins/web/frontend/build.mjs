// Build the workshop page: src/ -> ../static/ (app.js, app.css, index.html, LICENSES.txt).
// Run `npm ci && npm run build` here; the built files are committed, so a Pi needs no Node.js.
import { build } from "esbuild";
import { copyFileSync, readFileSync, writeFileSync, mkdirSync } from "node:fs";

const out = new URL("../static/", import.meta.url).pathname;
mkdirSync(out, { recursive: true });

await build({
  entryPoints: ["src/main.js"],
  bundle: true,
  minify: true,
  format: "esm",
  target: "es2020",
  outfile: out + "app.js",
  legalComments: "none",
  logLevel: "info",
});
copyFileSync("src/index.html", out + "index.html");
copyFileSync("src/app.css", out + "app.css");

// The vendored libraries' licences and versions, kept beside the bundle.
const lock = JSON.parse(readFileSync("package-lock.json", "utf8"));
const parts = [];
for (const [path, info] of Object.entries(lock.packages)) {
  if (!path.startsWith("node_modules/")) continue;
  const name = path.slice("node_modules/".length);
  if (name.includes("esbuild")) continue; // the build tool, not bundled
  let text = "";
  for (const f of ["LICENSE", "LICENSE.md", "LICENSE.txt"]) {
    try { text = readFileSync(path + "/" + f, "utf8"); break; } catch { /* next */ }
  }
  parts.push(`== ${name} ${info.version} (${info.license}) ==\n\n${text.trim()}\n`);
}
writeFileSync(out + "LICENSES.txt",
  "Libraries bundled into app.js, with their versions and licences.\n\n" + parts.join("\n"));
