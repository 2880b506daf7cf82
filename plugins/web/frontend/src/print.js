// The print panel: printer, profile, the technology's settings as a form generated from its
// schema (only changed values are sent), the estimate, Start, progress, temperatures,
// Pause / Resume / change settings while paused / Cancel, and the history.
import { getJSON, sendJSON, modelQuery, enc, getKey } from "./api.js";
import { state, emit } from "./store.js";

const ACTIVE = new Set(["queued", "running", "pausing", "paused", "interrupted"]);
const $ = (id) => document.getElementById(id);

function el(tag, props = {}, ...kids) {
  const e = Object.assign(document.createElement(tag), props);
  e.append(...kids);
  return e;
}

function clock(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return "–";
  s = Math.round(s);
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), sec = s % 60;
  return h ? `${h} h ${String(m).padStart(2, "0")} min` : `${m} min ${String(sec).padStart(2, "0")} s`;
}

export class PrintPanel {
  constructor({ onError }) {
    this.onError = onError;
    this.schema = [];
    this.base = {}; // the profile's values: a setting is sent only when it differs
    this.job = null;
    this.timer = null;
    this.estimateSeq = 0;
    $("printer-select").addEventListener("change", () => this.choosePrinter($("printer-select").value));
    $("print-estimate").addEventListener("click", () => this.estimate());
    $("print-start").addEventListener("click", () => this.run(() => this.start()));
    $("print-pause").addEventListener("click", () => this.run(() => this.action("pause")));
    $("print-resume").addEventListener("click", () => this.run(() => this.resume()));
    $("print-apply").addEventListener("click", () => this.run(() => this.applyChanges()));
    $("print-cancel").addEventListener("click", () => this.run(() => this.action("cancel")));
    $("emergency-stop").addEventListener("click", () => this.run(() => this.emergencyStop()));
  }

  async run(fn) {
    $("print-error").hidden = true;
    try { await fn(); } catch (e) { this.showError(e.message); }
  }

  showError(msg) { $("print-error").textContent = msg; $("print-error").hidden = false; }

  get printer() { return state.printers.find((p) => p.name === state.printer) || null; }

  async init() {
    state.printers = await getJSON("/api/v1/printers");
    const sel = $("printer-select");
    sel.replaceChildren(...state.printers.map((p) =>
      el("option", { value: p.name, textContent: `${p.name} (${p.technology})` })));
    const kept = localStorage.getItem("lipro-printer");
    const first = state.printers.find((p) => p.name === kept) || state.printers[0];
    if (first) await this.choosePrinter(first.name);
    this.listen();
    this.poll();
  }

  /** The server's events (WebSocket): job, layer, printer and temperature changes as they
   * happen; polling stays as the slow fallback. */
  listen() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const ws = new WebSocket(`${scheme}://${location.host}/api/v1/events?key=${encodeURIComponent(getKey())}`);
    ws.onmessage = (m) => {
      let ev;
      try { ev = JSON.parse(m.data); } catch { return; }
      if (ev.event === "job" && ev.job && (ev.job.id === this.job?.id
        || (ev.job.printer === state.printer && !ACTIVE.has(this.job?.state)))) {
        this.job = ev.job;
      } else if (ev.event === "layer" && this.job && ev.job === this.job.id) {
        Object.assign(this.job, { layer: ev.layer, progress: ev.progress });
      } else if (ev.event === "printer" && ev.printer) {
        state.printers = state.printers.map((p) => (p.name === ev.printer.name ? ev.printer : p));
      } else if (ev.event === "temperatures") {
        const p = state.printers.find((x) => x.name === ev.printer);
        if (p) p.temperatures = ev.temperatures;
        if (this.job && this.job.printer === ev.printer) this.job.temperatures = ev.temperatures;
      } else return;
      this.showJob();
    };
    ws.onclose = () => setTimeout(() => this.listen(), 3000);
  }

  async choosePrinter(name) {
    state.printer = name;
    localStorage.setItem("lipro-printer", name);
    $("printer-select").value = name;
    const p = this.printer;
    const profiles = await getJSON(`/api/v1/preview/profiles?tech=${encodeURIComponent(p.technology)}`);
    const sel = $("profile-select");
    sel.replaceChildren(...profiles.map((x) => el("option", { value: x.name, textContent: x.name,
      title: x.description })));
    if (p.profile && !profiles.some((x) => x.name === p.profile)) {
      sel.prepend(el("option", { value: p.profile, textContent: p.profile }));
    }
    sel.value = p.profile || (profiles[0] && profiles[0].name) || "";
    await this.loadSchema();
    emit("printer", name);
  }

  async loadSchema() {
    const p = this.printer;
    const q = new URLSearchParams({ profile: $("profile-select").value });
    this.schema = await getJSON(`/api/v1/preview/schema/${encodeURIComponent(p.technology)}?${q}`);
    this.base = Object.fromEntries(this.schema.map((s) => [s.name, s.value]));
    for (const [k, v] of Object.entries(p.settings || {})) if (k in this.base) this.base[k] = v;
    const form = $("settings-form");
    form.replaceChildren(...this.schema.map((s) => this.field(s)));
    this.markChanged();
    this.clearEstimate();
  }

  field(s) {
    const id = `setting-${s.name}`;
    const v = this.base[s.name];
    let input;
    if (s.choices) {
      input = el("select", { id });
      for (const c of s.choices) input.append(el("option", { value: String(c), textContent: String(c) }));
      input.value = String(v);
    } else if (s.type === "bool") {
      input = el("input", { id, type: "checkbox", checked: !!v });
    } else if (s.type === "int" || s.type === "float") {
      input = el("input", { id, type: "number", value: String(v), step: s.type === "int" ? "1" : "any" });
      if (s.minimum !== null) input.min = String(s.minimum);
      if (s.maximum !== null) input.max = String(s.maximum);
    } else if (typeof v === "string" && v.includes("\n")) {
      input = el("textarea", { id, rows: 3, value: v });
    } else {
      input = el("input", { id, type: "text", value: Array.isArray(v) ? v.join(",") : String(v ?? "") });
    }
    input.name = s.name;
    input.addEventListener("input", () => { input.dataset.touched = "1"; });
    input.addEventListener("change", () => {
      input.dataset.touched = "1";
      this.markChanged();
      this.clearEstimate();
      emit("settings");
    });
    const unit = s.unit ? ` (${s.unit})` : "";
    const label = el("label", { htmlFor: id, textContent: s.name.replace(/_/g, " ") + unit,
      title: `${s.help}${s.range ? `; ${s.range}` : ""}; default ${s.default}` });
    return el("div", { className: "setting" }, label, input);
  }

  /** The settings whose form value differs from the profile's: {name: value}. */
  changed() {
    const out = {};
    for (const s of this.schema) {
      const input = $(`setting-${s.name}`);
      if (!input || !input.dataset.touched) continue; // only what the user changed
      let v;
      if (s.type === "bool") v = input.checked;
      else if (s.type === "int" || s.type === "float") {
        if (input.value === "") continue;
        v = Number(input.value);
      } else v = input.value;
      const base = this.base[s.name];
      const same = Array.isArray(base) ? base.join(",") === v : String(base) === String(v);
      if (!same) out[s.name] = v;
    }
    return out;
  }

  markChanged() {
    const ch = this.changed();
    for (const s of this.schema) {
      const row = $(`setting-${s.name}`)?.parentElement;
      if (row) row.classList.toggle("changed", s.name in ch);
    }
    const n = Object.keys(ch).length;
    $("settings-changed").textContent = n ? `${n} changed` : "";
  }

  /** Forget the shown estimate (the file, its values or the settings changed). */
  clearEstimate() {
    this.estimateSeq++;
    $("estimate").textContent = "";
  }

  /** The whole job's time, material and layers for the open file (cached by the server):
   * on request, as it plans every layer. */
  async estimate() {
    const seq = ++this.estimateSeq;
    const out = $("estimate");
    if (!state.file || !state.printer || !/\.(p3d|stl)$/i.test(state.file)) {
      out.textContent = "";
      return;
    }
    out.textContent = "estimating…";
    const q = new URLSearchParams(modelQuery(state.values, state.printer));
    for (const [k, v] of Object.entries(this.changed())) q.append("set", `${k}=${v}`);
    try {
      const e = await getJSON(`/api/v1/preview/estimate/${enc(state.file)}?${q}`);
      if (seq !== this.estimateSeq) return;
      const parts = [`${e.layers} layers`, `about ${clock(e.estimated_time_s)}`];
      if (e.material_ml !== undefined) parts.push(`${e.material_ml} ml`);
      if (e.filament_m !== undefined) parts.push(`${e.filament_m} m filament`);
      if (e.mass_g !== undefined) parts.push(`${e.mass_g} g`);
      out.textContent = "Estimate: " + parts.join(" · ");
    } catch (e) {
      if (seq === this.estimateSeq) out.textContent = `no estimate: ${e.message}`;
    }
  }

  async start() {
    if (!state.file) throw new Error("open a file first");
    const body = { file: state.file, printer: state.printer, params: state.values,
      settings: this.changed() };
    this.job = await sendJSON("/api/v1/jobs", "POST", body);
    this.showJob();
    this.poll();
  }

  async action(what) {
    if (!this.job) return;
    this.job = await sendJSON(`/api/v1/jobs/${this.job.id}/${what}`, "POST");
    this.showJob();
  }

  /** While paused: the form's settings that differ from the job's own. */
  jobChanges() {
    const ch = this.changed(), own = (this.job && this.job.settings) || {};
    const out = {};
    for (const [k, v] of Object.entries(ch)) if (String(own[k]) !== String(v)) out[k] = v;
    return out;
  }

  async applyChanges() {
    const settings = this.jobChanges();
    if (!Object.keys(settings).length) return;
    this.job = await sendJSON(`/api/v1/jobs/${this.job.id}`, "PATCH", { settings });
    this.showJob();
  }

  async resume() {
    if (this.job && this.job.state === "paused") await this.applyChanges();
    await this.action("resume");
  }

  async emergencyStop() {
    const name = (this.job && ACTIVE.has(this.job.state) && this.job.printer) || state.printer;
    if (!name) return;
    await sendJSON(`/api/v1/printers/${encodeURIComponent(name)}/emergency-stop`, "POST");
    this.showError(`Emergency stop sent to ${name} (M112); check the printer before printing again.`);
  }

  async poll() {
    clearTimeout(this.timer);
    try {
      if (this.job) this.job = await getJSON(`/api/v1/jobs/${this.job.id}`);
      state.printers = await getJSON("/api/v1/printers");
      const p = this.printer;
      if (!this.job && p && p.job !== null && p.job !== undefined) {
        this.job = await getJSON(`/api/v1/jobs/${p.job}`);
      }
      this.showJob();
      await this.history();
    } catch (e) { if (e.status === 401) return; }
    const busy = this.job && ACTIVE.has(this.job.state);
    this.timer = setTimeout(() => this.poll(), busy ? 1000 : 3000);
  }

  showJob() {
    const j = this.job, p = this.printer;
    const prog = $("progress");
    const st = j ? j.state : "";
    prog.dataset.state = st;
    prog.dataset.layer = j ? String(j.layer ?? "") : "";
    const layers = j && j.layers ? j.layers[1] - j.layers[0] : 0;
    const done = j ? Math.round(j.progress || 0) : 0;
    $("progress-fill").style.width = `${j ? j.progress || 0 : 0}%`;
    $("progress-text").textContent = j
      ? `#${j.id} ${j.file}: ${st} · layer ${Math.min((j.layer ?? 0) + 1, j.layer_count || 0)} of `
        + `${j.layer_count ?? layers} · ${done} % · ${clock(j.remaining_s)} left`
        + (j.error ? ` · ${j.error}` : "")
      : "no job";
    const temps = (j && ACTIVE.has(st) && j.temperatures) || (p && p.temperatures) || {};
    $("temperatures").textContent = Object.entries(temps).map(([k, [a, t]]) =>
      `${k === "T" ? "nozzle" : k === "B" ? "bed" : k} ${Math.round(a)} / ${Math.round(t)} °C`).join(" · ");
    $("print-start").disabled = !!(j && ACTIVE.has(st) && st !== "queued");
    $("print-pause").disabled = !(st === "running");
    $("print-resume").disabled = !(st === "paused" || st === "interrupted");
    $("print-apply").disabled = !(st === "paused" || st === "interrupted");
    $("print-cancel").disabled = !(j && ACTIVE.has(st) && st !== "cancelled");
    $("printer-status").textContent = p ? `${p.name}: ${p.state}` : "";
  }

  async history() {
    const jobs = await getJSON(`/api/v1/jobs?printer=${encodeURIComponent(state.printer || "")}`);
    $("history").replaceChildren(...jobs.filter((j) => !ACTIVE.has(j.state)).slice(0, 20).map((j) => {
      const when = j.finished ? new Date(j.finished * 1000).toLocaleString() : "";
      return el("li", {}, el("span", { className: `state-${j.state}`, textContent: j.state }),
        ` #${j.id} ${j.file} · ${j.layer_count ?? ""} layers · ${when}`
        + (j.error ? ` · ${j.error}` : ""));
    }));
  }
}
