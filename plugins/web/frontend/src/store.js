// A tiny event hub for the page's shared state (the open file, values, printer).
const listeners = {};
export const state = { file: null, values: {}, params: [], printer: null, printers: [] };
export const on = (ev, fn) => (listeners[ev] ||= []).push(fn);
export const emit = (ev, ...a) => (listeners[ev] || []).forEach((fn) => fn(...a));
