// The mask: a form generated from the script's param() declarations. A change calls
// onChange after DELAY ms of quiet; values differing from the defaults are kept per file.
import { load, save } from "./api.js";

export const DELAY = 300;
const valuesKey = (path) => `lipro-params:${path}`;

function el(tag, props = {}, ...kids) {
  const e = Object.assign(document.createElement(tag), props);
  e.append(...kids);
  return e;
}

function decimals(step) {
  const s = String(step);
  return s.includes(".") ? s.split(".")[1].length : 0;
}

export class Mask {
  constructor(form, { onChange }) {
    this.form = form;
    this.onChange = onChange;
    this.params = [];
    this.path = null;
    this.values = {};
    this.timer = null;
  }

  /** The stored values for `path` that its declarations still accept. */
  stored(path, params) {
    const kept = load(valuesKey(path), {});
    const out = {};
    for (const p of params) if (p.name in kept) out[p.name] = kept[p.name];
    return out;
  }

  show(path, params) {
    this.path = path;
    this.params = params;
    this.values = this.stored(path, params);
    this.form.replaceChildren();
    const groups = new Map();
    for (const p of params) {
      const g = p.group || "";
      if (!groups.has(g)) groups.set(g, []);
      groups.get(g).push(p);
    }
    for (const [g, ps] of groups) {
      const box = g ? el("fieldset", {}, el("legend", { textContent: g })) : this.form;
      for (const p of ps) box.append(this.field(p));
      if (g) this.form.append(box);
    }
    if (!params.length) this.form.append(el("p", { className: "muted small",
      textContent: "This script declares no parameters (param(\"name\", default, ...))." }));
  }

  value(p) { return p.name in this.values ? this.values[p.name] : p.default; }

  field(p) {
    const id = `param-${p.name}`;
    const label = el("label", { htmlFor: id, textContent: p.help || p.name,
      title: `${p.name} (${p.type})` });
    const wrap = el("div", { className: "param" }, label);
    const v = this.value(p);
    let input;
    if (p.choices) {
      input = el("select", { id });
      for (const c of p.choices) input.append(el("option", { value: String(c), textContent: String(c) }));
      input.value = String(v);
    } else if (p.type === "bool") {
      input = el("input", { id, type: "checkbox", checked: !!v });
    } else if (p.type === "int" || p.type === "float") {
      const step = p.step ?? (p.type === "int" ? 1 : stepFor(p));
      input = el("input", { id, type: "number", step: String(step), value: String(v) });
      if (p.minimum !== null && p.minimum !== undefined) input.min = String(p.minimum);
      if (p.maximum !== null && p.maximum !== undefined) input.max = String(p.maximum);
      if (input.min && input.max) {
        const slider = el("input", { type: "range", min: input.min, max: input.max,
          step: String(step), value: String(v), tabIndex: -1 });
        slider.setAttribute("aria-label", `${p.name} slider`);
        slider.addEventListener("input", () => {
          input.value = Number(slider.value).toFixed(decimals(step));
          this.set(p, input.value);
        });
        input.addEventListener("input", () => { slider.value = input.value; });
        wrap.append(slider);
      }
    } else {
      input = el("input", { id, type: "text", value: String(v) });
    }
    input.dataset.testid = id;
    input.name = p.name;
    const read = () => (p.type === "bool" ? input.checked : input.value);
    input.addEventListener(p.type === "bool" || p.choices ? "change" : "input", () => this.set(p, read()));
    const cell = p.unit ? el("span", {}, input, el("span", { className: "unit", textContent: ` ${p.unit}` }))
      : input;
    wrap.insertBefore(cell, wrap.children[1] || null);
    return wrap;
  }

  set(p, raw) {
    let v = raw;
    if (p.type === "int" || p.type === "float") {
      if (raw === "" || !Number.isFinite(Number(raw))) return; // still typing
      v = p.type === "int" ? Math.round(Number(raw)) : Number(raw);
    } else if (p.choices && p.type !== "str") {
      v = p.type === "bool" ? raw === "true" : Number(raw);
    }
    if (v === p.default) delete this.values[p.name];
    else this.values[p.name] = v;
    save(valuesKey(this.path), this.values);
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.onChange(this.values), DELAY);
  }

  /** Set several values at once (a preset, or {} for the defaults) and re-render now. */
  apply(values) {
    const known = new Map(this.params.map((p) => [p.name, p]));
    this.values = {};
    for (const [k, raw] of Object.entries(values)) {
      const p = known.get(k);
      if (!p) continue;
      let v = raw;
      if (p.type === "int" || p.type === "float") v = Number(raw);
      else if (p.type === "bool") v = raw === true || raw === "true";
      if (v !== p.default) this.values[k] = v;
    }
    save(valuesKey(this.path), this.values);
    this.show(this.path, this.params);
    clearTimeout(this.timer);
    this.onChange(this.values);
  }
}

function stepFor(p) {
  if (p.minimum === null || p.maximum === null || p.minimum === undefined) return "any";
  const span = p.maximum - p.minimum;
  return span >= 100 ? 1 : span >= 10 ? 0.1 : 0.01;
}
