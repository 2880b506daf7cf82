// The LIPRO workshop page: wires the files list, editor, mask, previews and print panel.
import { adoptKeyFromUrl, onKeyNeeded, setKey, api, getJSON, sendJSON, enc, modelQuery }
  from "./api.js";
import { state, on } from "./store.js";
import { Files, saveBlob } from "./files.js";
import { Editor } from "./editor.js";
import { Mask } from "./mask.js";
import { View3D, readMeshPack } from "./view3d.js";
import { LayerView, legend } from "./layers.js";
import { PrintPanel } from "./print.js";

const $ = (id) => document.getElementById(id);
const MODEL = /\.(p3d|stl)$/i;

// -- the key -----------------------------------------------------------------------------
adoptKeyFromUrl();
let keyWaiters = [];
function askKey() {
  const dlg = $("key-dialog");
  if (!dlg.open) { $("key-input").value = ""; dlg.showModal(); }
  return new Promise((resolve) => keyWaiters.push(resolve));
}
$("key-form").addEventListener("submit", () => {
  setKey($("key-input").value.trim());
  const w = keyWaiters; keyWaiters = [];
  w.forEach((f) => f());
});
$("key-button").addEventListener("click", () => askKey().then(() => location.reload()));
onKeyNeeded(askKey);

// -- script errors -----------------------------------------------------------------------
function showScriptError(msg) {
  const box = $("script-error");
  if (!msg) { box.hidden = true; box.textContent = ""; editor.markLine(null); return; }
  box.textContent = msg;
  box.hidden = false;
  const m = /, line (\d+)/.exec(msg);
  box.dataset.line = m ? m[1] : "";
  editor.markLine(m ? Number(m[1]) : null);
}

// -- the parts ---------------------------------------------------------------------------
const files = new Files($("file-list"), { onOpen: (f) => openFile(f.path), onError: showScriptError });
const listing = files.refresh(); // asked for first: the list shows while the rest starts
const editor = new Editor($("editor"), {
  onSave: () => saveFile(),
  onDirty: (d) => { $("dirty").textContent = d ? "unsaved" : ""; $("save").disabled = !d; },
});
const mask = new Mask($("mask"), { onChange: (values) => { state.values = values; renderAll(); } });
const view = new View3D($("preview-3d"));
const layers = new LayerView($("layer-view"));
const print = new PrintPanel({ onError: showScriptError });

$("save").addEventListener("click", () => saveFile());
$("show-components").addEventListener("change", () => render3d());
$("view-fit").addEventListener("click", () => view.fit(lastBounds));
$("show-travel").addEventListener("change", (e) => { layers.travel = e.target.checked; layers.draw(); });
$("mask-reset").addEventListener("click", () => mask.apply({}));
$("upload").addEventListener("change", (e) => files.upload([...e.target.files]));
$("upload").parentElement.addEventListener("keydown", (e) => {
  if (e.key === "Enter" || e.key === " ") { e.preventDefault(); $("upload").click(); }
});
$("example-new").addEventListener("click", async () => {
  try {
    const f = await files.fromExample($("example-select").value);
    await openFile(f.path);
  } catch (e) { showScriptError(e.message); }
});
for (const fmt of ["stl", "3mf"]) {
  $(`export-${fmt}`).addEventListener("click", async (e) => {
    e.preventDefault();
    if (!state.file) return;
    try {
      const q = query();
      const blob = await (await api(`/api/v1/files/${enc(state.file)}/export.${fmt}?${q}`)).blob();
      saveBlob(blob, state.file.split("/").pop().replace(/\.[^.]+$/, "") + "." + fmt);
    } catch (err) { showScriptError(err.message); }
  });
}

// -- files -------------------------------------------------------------------------------
async function openFile(path) {
  state.file = path;
  files.current = path;
  files.render();
  localStorage.setItem("lipro-file", path);
  $("current-file").textContent = path;
  if (MODEL.test(path)) canvas3d.dataset.state = "rendering"; // a new part is on its way
  const text = await (await api(`/api/v1/files/${enc(path)}`)).text();
  if (state.file !== path) return; // another file was opened meanwhile: it is the one shown
  editor.open(path, text);
  showScriptError(null);
  await loadParams();
}

async function saveFile() {
  if (!state.file) return;
  await api(`/api/v1/files/${enc(state.file)}`, { method: "PUT", body: editor.text });
  editor.markSaved();
  files.refresh();
  await loadParams();
}

async function loadParams() {
  const file = state.file;
  if (!MODEL.test(file)) { mask.show(file, []); return; }
  try {
    const params = /\.p3d$/i.test(file) ? await getJSON(`/api/v1/preview/params/${enc(file)}`) : [];
    if (state.file !== file) return; // a newer file's mask is on its way
    state.params = params;
    mask.show(state.file, params);
    state.values = { ...mask.values };
    await loadPresets();
    if (state.file !== file) return;
    showScriptError(null);
    renderAll();
  } catch (e) {
    if (state.file !== file) return;
    mask.show(file, []);
    showScriptError(e.message);
    failed(e.message);
  }
}

// -- presets (NAME.p3d.json, OpenSCAD Customizer format) ----------------------------------
let presets = {};
async function loadPresets() {
  const sel = $("preset-select");
  sel.replaceChildren(new Option("preset…", ""));
  if (!/\.p3d$/i.test(state.file)) return;
  presets = (await getJSON(`/api/v1/preview/presets/${enc(state.file)}`)).parameterSets || {};
  for (const name of Object.keys(presets)) sel.append(new Option(name, name));
}
$("preset-select").addEventListener("change", (e) => {
  if (e.target.value && presets[e.target.value]) mask.apply(presets[e.target.value]);
});
$("preset-save").addEventListener("click", async () => {
  const name = prompt("Save these values as the preset named:", $("preset-select").value || "");
  if (!name) return;
  const all = Object.fromEntries(state.params.map((p) => [p.name, mask.value(p)]));
  await sendJSON(`/api/v1/preview/presets/${enc(state.file)}`, "PUT", { name, values: all });
  await loadPresets();
  $("preset-select").value = name;
});

// -- rendering: a newer change supersedes a render in progress ---------------------------
/** The model query for the open file: its values, the printer, the changed settings. */
function query(extra = {}) {
  const q = new URLSearchParams(modelQuery(state.values, state.printer, extra));
  for (const [k, v] of Object.entries(print.changed())) q.append("set", `${k}=${v}`);
  return q.toString();
}

let seq3d = 0, ctl3d = null, lastBounds = null;
const canvas3d = $("preview-3d");

function failed(msg) {
  canvas3d.dataset.state = "error";
  $("preview-note").textContent = msg ? "script error" : "";
}

// the previews are drawn for the chosen printer's bed: a file opened while the printers
// still load waits for them, so one render runs (two would race, the first shown briefly)
let printersLoaded;
const printersReady = new Promise((resolve) => { printersLoaded = resolve; });
let renderedFor; // the printer of the previews shown

async function renderAll() {
  await printersReady;
  renderedFor = state.printer;
  print.clearEstimate();
  await render3d(); // the solid first: it is what a mask change is for
  renderLayer(true);
}

async function render3d() {
  if (!state.file || !MODEL.test(state.file)) return;
  const seq = ++seq3d;
  if (ctl3d) ctl3d.abort();
  ctl3d = new AbortController();
  canvas3d.dataset.state = "rendering";
  $("preview-note").textContent = "rendering…";
  const q = query($("show-components").checked ? { view: "components" } : {});
  try {
    const res = await api(`/api/v1/preview/mesh/${enc(state.file)}?${q}`, { signal: ctl3d.signal });
    const pack = readMeshPack(await res.arrayBuffer());
    if (seq !== seq3d) return; // a newer change is on its way: never show a stale result
    const triangles = view.show(pack, `${state.file}|${state.printer}`); // re-framed on another bed
    lastBounds = pack.header.bounds;
    const [lo, hi] = pack.header.bounds;
    $("bbox").textContent = hi.map((v, i) => (v - lo[i]).toFixed(1)).join(" × ") + " mm"
      + (pack.header.volume ? ` · ${(pack.header.volume / 1000).toFixed(1)} cm³` : "");
    canvas3d.dataset.triangles = String(triangles);
    canvas3d.dataset.state = "ready";
    $("preview-note").textContent = "";
    showScriptError(null);
    setLayerCount(pack.header.layers);
  } catch (e) {
    if (e.name === "AbortError" || seq !== seq3d) return;
    showScriptError(e.message);
    failed(e.message);
  }
}

// The layer preview follows the slider at once: a move while a layer is on its way asks for
// the newest value as soon as that layer's Section has come (never a queue of stale ones).
let seqLayer = 0, layerBusy = false, layerAgain = false, ctlLayer = null;
const slider = $("layer-slider");
function setLayerCount(n) {
  if (!n) return;
  const keep = Math.min(Number(slider.value), n - 1);
  slider.max = String(n - 1);
  slider.value = String(keep);
}
slider.addEventListener("input", () => {
  if (layerBusy) layerAgain = true;
  else renderLayer(false);
});

async function renderLayer(reframe) {
  if (!state.file || !MODEL.test(state.file) || !state.printer) return;
  const seq = ++seqLayer;
  const k = Number(slider.value);
  const key = reframe ? `${state.file}|${state.printer}|${seq}` : `${state.file}|${state.printer}`;
  if (ctlLayer) ctlLayer.abort(); // the tool paths of a layer no longer wanted
  const ctl = ctlLayer = new AbortController();
  const ask = (extra) =>
    getJSON(`/api/v1/preview/layer/${enc(state.file)}?${query({ k, ...extra })}`, { signal: ctl.signal });
  layerBusy = true;
  try {
    // the Section (sliced alone: quick) and the tool paths are asked for together, unless
    // the last layer shown had no tool paths (a DLP layer: its one answer is all); the
    // first answer is drawn (the tool paths may come first: planned ahead on the server)
    const first = ask({ paths: 0 });
    const full = layers.layer?.paths !== undefined ? ask({}) : null;
    for (const p of [first, full]) p?.catch(() => {}); // (errors are reported where awaited)
    const L0 = await (full ? Promise.race([first, full]) : first);
    if (seq !== seqLayer) return;
    await drawLayer(L0, k, key, seq);
    layerDone();
    if (L0.paths !== null) return;
    const L = await (full || ask({}));
    if (seq === seqLayer) await drawLayer(L, k, key, seq);
  } catch (e) {
    if (e.name !== "AbortError" && seq === seqLayer) $("layer-label").textContent = e.message;
  } finally {
    if (seq === seqLayer) layerDone();
  }
}

/** The Section is drawn (or the layer failed): a slider move since then goes now. */
function layerDone() {
  layerBusy = false;
  if (layerAgain) { layerAgain = false; renderLayer(false); }
}

async function drawLayer(L, k, key, seq) {
  setLayerCount(L.count);
  let bitmap = null;
  if (L.image) {
    const blob = await (await api(`/api/v1/preview/bitmap/${enc(state.file)}?${query({ k })}`)).blob();
    bitmap = await createImageBitmap(blob);
    if (seq !== seqLayer) return;
  }
  layers.show(L, bitmap, key);
  legend($("layer-legend"), L);
  $("layer-label").textContent = `${L.index + 1} of ${L.count} · z = ${L.z} mm`;
  $("layer-view").dataset.layer = String(L.index);
  $("layer-view").dataset.paths = L.paths ? String(L.index) : ""; // its tool paths drawn
}

on("printer", async () => {
  await printersReady;
  if (state.file && state.printer !== renderedFor) renderAll();
});
on("settings", async () => {
  if (!state.file) return;
  await render3d(); // its layer count sets the slider's range before a layer is asked for
  renderLayer(false);
});

// -- start -------------------------------------------------------------------------------
async function start() {
  const list = await listing;
  const examples = await getJSON("/api/v1/preview/examples");
  $("example-select").replaceChildren(...examples.map((x) => new Option(x.name, x.name)));
  try {
    await print.init();
  } finally {
    printersLoaded();
  }
  const kept = localStorage.getItem("lipro-file");
  // the file of the last visit, unless one was opened while the printers loaded
  if (!state.file && kept && list.some((f) => f.path === kept)) await openFile(kept);
}
start().catch((e) => showScriptError(e.message));
