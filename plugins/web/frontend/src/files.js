// The files list: thumbnails, open, download, rename, delete, upload by drag and drop,
// and "new from example".
import { api, getJSON, enc, sendJSON } from "./api.js";

const MODELS = new Set(["p3d", "stl"]);
const thumbs = new Map(); // "path@modified" -> object URL

function size(n) {
  return n < 1024 ? `${n} B` : n < 1048576 ? `${(n / 1024).toFixed(1)} kB`
    : `${(n / 1048576).toFixed(1)} MB`;
}

function el(tag, props = {}, ...kids) {
  const e = Object.assign(document.createElement(tag), props);
  e.append(...kids);
  return e;
}

export class Files {
  constructor(list, { onOpen, onError }) {
    this.list = list;
    this.onOpen = onOpen;
    this.onError = onError;
    this.current = null;
    this.files = [];
    for (const ev of ["dragenter", "dragover"]) {
      list.addEventListener(ev, (e) => { e.preventDefault(); list.classList.add("drop"); });
    }
    list.addEventListener("dragleave", () => list.classList.remove("drop"));
    list.addEventListener("drop", (e) => {
      e.preventDefault();
      list.classList.remove("drop");
      this.upload([...e.dataTransfer.files]);
    });
  }

  async refresh() {
    this.files = await getJSON("/api/v1/files");
    this.render();
    return this.files;
  }

  render() {
    this.list.replaceChildren(...this.files.map((f) => this.row(f)));
  }

  row(f) {
    const li = el("li", { className: f.path === this.current ? "current" : "" });
    li.dataset.path = f.path;
    const pic = MODELS.has(f.kind) ? el("img", { alt: "", loading: "lazy" })
      : el("span", { className: "kind", textContent: f.kind });
    if (MODELS.has(f.kind)) this.thumbnail(f, pic);
    const name = el("button", { className: "name", textContent: f.path, title: "open" });
    name.addEventListener("click", () => this.onOpen(f));
    const date = new Date(f.modified * 1000).toLocaleString();
    const meta = el("span", { className: "meta" }, `${f.kind} · ${size(f.size)} · ${date}`);
    const act = (label, fn, title) => {
      const b = el("button", { textContent: label, title, type: "button" });
      b.addEventListener("click", () => fn(f).catch((e) => this.onError(e.message)));
      meta.append(b);
    };
    act("↓", (x) => this.download(x), "download");
    act("rename", (x) => this.rename(x), "rename or move");
    act("delete", (x) => this.remove(x), "delete");
    li.append(pic, name, meta);
    return li;
  }

  async thumbnail(f, img) {
    const key = `${f.path}@${f.modified}`;
    if (!thumbs.has(key)) {
      try {
        const blob = await (await api(`/api/v1/preview/thumbnail/${enc(f.path)}`)).blob();
        thumbs.set(key, URL.createObjectURL(blob));
      } catch { thumbs.set(key, ""); }
    }
    if (thumbs.get(key)) img.src = thumbs.get(key);
  }

  async download(f) {
    const blob = await (await api(`/api/v1/files/${enc(f.path)}`)).blob();
    saveBlob(blob, f.path.split("/").pop());
  }

  async rename(f) {
    const to = prompt(`Rename ${f.path} to:`, f.path);
    if (!to || to === f.path) return;
    await sendJSON(`/api/v1/files/${enc(f.path)}/move`, "POST", { to });
    if (this.current === f.path) this.current = to;
    await this.refresh();
  }

  async remove(f) {
    if (!confirm(`Delete ${f.path}? This cannot be undone.`)) return;
    await api(`/api/v1/files/${enc(f.path)}`, { method: "DELETE" });
    await this.refresh();
  }

  async upload(files) {
    try {
      for (const file of files) {
        const body = new FormData();
        body.append("file", file, file.name);
        await api("/api/v1/files", { method: "POST", body });
      }
    } catch (e) { this.onError(e.message); }
    await this.refresh();
  }

  async fromExample(name) {
    const f = await sendJSON(`/api/v1/preview/examples/${encodeURIComponent(name)}`, "POST");
    await this.refresh();
    return f;
  }
}

export function saveBlob(blob, name) {
  const a = el("a", { href: URL.createObjectURL(blob), download: name });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}
