// The script editor: CodeMirror 6 with Python, line numbers, Ctrl-S, an error line marker.
// Unsaved text is kept in localStorage per file, so a reload keeps it.
import { EditorView, basicSetup } from "codemirror";
import { python } from "@codemirror/lang-python";
import { keymap, Decoration } from "@codemirror/view";
import { StateEffect, StateField } from "@codemirror/state";
import { load, save } from "./api.js";

const setError = StateEffect.define();
const errorLine = StateField.define({
  create: () => Decoration.none,
  update(deco, tr) {
    deco = deco.map(tr.changes);
    for (const e of tr.effects) {
      if (!e.is(setError)) continue;
      const line = e.value;
      deco = line && line <= tr.state.doc.lines
        ? Decoration.set([Decoration.line({ class: "cm-error-line" }).range(
          tr.state.doc.line(line).from)])
        : Decoration.none;
    }
    return deco;
  },
  provide: (f) => EditorView.decorations.from(f),
});

const draftKey = (path) => `lipro-draft:${path}`;

export class Editor {
  constructor(parent, { onSave, onDirty }) {
    this.path = null;
    this.saved = "";
    this.onDirty = onDirty;
    this.view = new EditorView({
      parent,
      extensions: [
        keymap.of([{ key: "Mod-s", preventDefault: true, run: () => { onSave(); return true; } }]),
        basicSetup,
        python(),
        errorLine,
        EditorView.updateListener.of((u) => { if (u.docChanged) this.changed(); }),
      ],
    });
  }

  get text() { return this.view.state.doc.toString(); }
  get dirty() { return this.path !== null && this.text !== this.saved; }

  /** Show `saved` (the file's text) for `path`, or the unsaved draft kept for it. */
  open(path, saved) {
    this.path = null; // no draft writes while the document is replaced
    this.saved = saved;
    const draft = load(draftKey(path), null);
    const text = draft !== null && draft !== saved ? draft : saved;
    this.view.dispatch({
      changes: { from: 0, to: this.view.state.doc.length, insert: text },
      effects: setError.of(null),
    });
    this.path = path;
    this.changed();
  }

  markSaved() {
    this.saved = this.text;
    localStorage.removeItem(draftKey(this.path));
    this.changed();
  }

  changed() {
    if (this.path === null) return;
    if (this.dirty) save(draftKey(this.path), this.text);
    else localStorage.removeItem(draftKey(this.path));
    this.onDirty(this.dirty);
  }

  /** Mark line `n` (1-based) as the error's, or clear the mark (null). */
  markLine(n) {
    this.view.dispatch({ effects: setError.of(n) });
    if (n && n <= this.view.state.doc.lines) {
      this.view.dispatch({
        effects: EditorView.scrollIntoView(this.view.state.doc.line(n).from, { y: "center" }),
      });
    }
  }
}
