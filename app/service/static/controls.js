// Facet playground: small DOM and data helpers, and the labelled form controls the page is made of.
// Plain browser JavaScript, no build step; exposes window.FacetUI for playground.js.
"use strict";

window.FacetUI = (() => {
  let uid = 0;
  // ------------------------------------------------------------------ small helpers

  function el(tag, attrs = {}, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) {
      if (v === false || v == null) continue;
      if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
      else e.setAttribute(k, v === true ? "" : String(v));
    }
    e.append(...children);
    return e;
  }
  const isObj = (v) => v !== null && typeof v === "object" && !Array.isArray(v);
  const round4 = (x) => Math.round(x * 1e4) / 1e4;
  const clamp = (x, lo, hi) => Math.min(hi, Math.max(lo, x));

  function getPath(obj, path) {
    return path.split(".").reduce((o, k) => (o == null ? undefined : o[k]), obj);
  }
  function setPath(obj, path, value) {
    const keys = path.split(".");
    let o = obj;
    for (const k of keys.slice(0, -1)) {
      if (!isObj(o[k])) o[k] = {};
      o = o[k];
    }
    o[keys[keys.length - 1]] = value;
  }
  function deepEqual(a, b) {
    return JSON.stringify(a) === JSON.stringify(b);
  }
  // The parts of `value` that differ from `base` (the server fills in the rest, so the request
  // stays short and renders the very same scene).
  function diff(value, base) {
    if (isObj(value) && isObj(base)) {
      const out = {};
      for (const k of Object.keys(value)) {
        const d = diff(value[k], base[k]);
        if (d !== undefined) out[k] = d;
      }
      return Object.keys(out).length ? out : undefined;
    }
    return deepEqual(value, base) ? undefined : value;
  }
  function merge(base, extra) {
    const out = structuredClone(base);
    for (const [k, v] of Object.entries(extra || {})) {
      out[k] = isObj(v) && isObj(out[k]) ? merge(out[k], v) : v;
    }
    return out;
  }
  function parseNumber(text) {
    const t = String(text).trim();
    return t === "" ? null : Number(t); // null / NaN reach the server, which names the field
  }
  function toHex(rgb) {
    return "#" + rgb.map((c) => Math.round(clamp(Number(c) || 0, 0, 1) * 255).toString(16).padStart(2, "0")).join("");
  }
  function fromHex(hex) {
    return [1, 3, 5].map((i) => round4(parseInt(hex.slice(i, i + 2), 16) / 255));
  }
  // the sRGB transfer function (IEC 61966-2-1), per channel in [0, 1]
  const toSrgb = (c) => (c <= 0.0031308 ? 12.92 * c : 1.055 * Math.pow(c, 1 / 2.4) - 0.055);
  const fromSrgb = (c) => (c <= 0.04045 ? c / 12.92 : Math.pow((c + 0.055) / 1.055, 2.4));
  function shellQuote(s) {
    return "'" + String(s).replace(/'/g, "'\\''") + "'";
  }

  // ------------------------------------------------------------------ controls

  // A labelled row. `path` names the scene field (as the API's error `field` does).
  function field(path, label, controls, id) {
    return el(
      "div",
      { class: "field", "data-path": path },
      el("label", { for: id }, label),
      el("span", { class: "ctl" }, ...controls),
      el("div", { class: "err", role: "alert" }),
    );
  }

  function numberBox(id, opts, value, onInput) {
    const box = el("input", {
      type: "number",
      id,
      min: opts.min,
      max: opts.boxMax ?? opts.max,
      step: opts.step ?? "any",
      "data-path": opts.path,
      "aria-label": opts.label,
    });
    box.value = value;
    if (onInput) box.addEventListener("input", () => onInput(parseNumber(box.value)));
    return box;
  }

  // kinds: range (slider + box), log (log slider + box), num, int, optnum (number or none),
  // select, check, color, intensity (colour + multiplier), text, vec3
  function control(spec, get, set, path) {
    const id = `c${++uid}`;
    const opts = { ...spec, path };
    const kind = spec.kind;
    let refresh;
    let controls;
    if (kind === "range" || kind === "log") {
      const toSlider = kind === "log" ? (v) => Math.log1p(v) / Math.log1p(spec.max) : (v) => v;
      const fromSlider = kind === "log" ? (t) => Math.round(Math.expm1(t * Math.log1p(spec.max)) * 1000) / 1000 : (t) => t;
      const slider = el("input", {
        type: "range",
        min: kind === "log" ? 0 : spec.min,
        max: kind === "log" ? 1 : spec.max,
        step: kind === "log" ? 0.001 : spec.step ?? 0.01,
        "aria-label": `${spec.label} slider`,
        "data-path": path,
      });
      const box = numberBox(id, opts, "", (v) => {
        if (Number.isFinite(v)) slider.value = toSlider(clamp(v, spec.min, spec.max));
        set(v);
      });
      slider.addEventListener("input", () => {
        const v = fromSlider(Number(slider.value));
        box.value = v;
        set(v);
      });
      refresh = () => {
        const v = get();
        box.value = v ?? "";
        if (Number.isFinite(v)) slider.value = toSlider(clamp(v, spec.min, spec.max));
      };
      controls = [slider, box];
    } else if (kind === "num" || kind === "int") {
      const box = numberBox(id, { ...opts, step: kind === "int" ? 1 : spec.step }, "", (v) => set(v));
      if (spec.placeholder) box.placeholder = spec.placeholder;
      refresh = () => {
        const v = get();
        box.value = v ?? "";
      };
      controls = [box];
    } else if (kind === "optnum") {
      // A number, or none (null) by a checkbox beside it: the box keeps the last number for later.
      let last = null;
      const box = numberBox(id, opts, "", (v) => {
        if (Number.isFinite(v)) last = v;
        set(v); // an emptied box sends null too: the server's "none"
      });
      if (spec.placeholder) box.placeholder = spec.placeholder;
      const none = el("input", { type: "checkbox", id: `${id}n`, "data-path": path, "aria-label": `${spec.label}: ${spec.noneLabel}` });
      none.addEventListener("change", () => {
        box.disabled = none.checked;
        if (none.checked) {
          set(null);
        } else {
          const v = last ?? spec.fallback();
          box.value = v;
          set(v);
        }
      });
      refresh = () => {
        const v = get();
        if (Number.isFinite(v)) last = v;
        none.checked = v == null;
        box.disabled = v == null;
        box.value = v ?? "";
      };
      controls = [box, el("label", { class: "inline", title: spec.noneHint || "" }, none, ` ${spec.noneLabel}`)];
    } else if (kind === "select") {
      const select = el("select", { id, "data-path": path, "aria-label": spec.label });
      for (const o of spec.options) select.append(el("option", { value: o, title: spec.titles?.[o] }, spec.labels?.[o] ?? String(o)));
      select.addEventListener("change", () => {
        const v = select.value;
        set(spec.parse ? spec.parse(v) : typeof spec.options[0] === "number" ? Number(v) : v);
      });
      refresh = () => {
        select.value = String(get() ?? "");
      };
      controls = [select];
    } else if (kind === "check") {
      const box = el("input", { type: "checkbox", id, "data-path": path, "aria-label": spec.label });
      box.addEventListener("change", () => set(box.checked));
      refresh = () => {
        box.checked = !!get();
      };
      controls = [box];
    } else if (kind === "color") {
      const pick = el("input", { type: "color", id, "data-path": path, "aria-label": spec.label });
      pick.addEventListener("input", () => set(fromHex(pick.value)));
      refresh = () => {
        pick.value = toHex(get());
      };
      controls = [pick];
    } else if (kind === "intensity") {
      // A light colour may exceed 1: a colour (its hue) times an intensity (its largest channel).
      const pick = el("input", { type: "color", id, "data-path": path, "aria-label": spec.label });
      const box = numberBox(`${id}i`, { min: 0, step: 0.05, path, label: `${spec.label} intensity` }, "", null);
      const update = () => {
        const k = parseNumber(box.value);
        set(fromHex(pick.value).map((c) => (Number.isFinite(k) ? round4(c * k) : k)));
      };
      pick.addEventListener("input", () => {
        if (parseNumber(box.value) === 0 && pick.value !== "#000000") box.value = 1; // black: a colour, not off
        update();
      });
      box.addEventListener("input", () => {
        if (parseNumber(box.value) > 0 && pick.value === "#000000") pick.value = "#ffffff";
        update();
      });
      box.title = "intensity (the largest channel); values over 1 are allowed";
      refresh = () => {
        const c = get();
        const k = Math.max(...c);
        pick.value = k > 0 ? toHex(c.map((x) => x / k)) : "#000000";
        box.value = round4(k);
      };
      controls = [pick, box];
    } else if (kind === "text") {
      const box = el("input", { type: "text", id, "data-path": path, "aria-label": spec.label });
      box.addEventListener("input", () => set(spec.parse ? spec.parse(box.value) : box.value));
      refresh = () => {
        box.value = get() ?? "";
      };
      controls = [box];
    } else if (kind === "vec3") {
      const boxes = [0, 1, 2].map((i) =>
        numberBox(i ? `${id}_${i}` : id, { step: spec.step ?? 0.1, min: spec.min, path, label: `${spec.label} ${spec.names[i]}` }, "", null),
      );
      boxes.forEach((b, i) => {
        b.placeholder = spec.names[i];
        b.title = spec.names[i];
        b.addEventListener("input", () => set(boxes.map((x) => parseNumber(x.value))));
      });
      refresh = () => {
        const v = get();
        boxes.forEach((b, i) => (b.value = v[i]));
      };
      controls = boxes;
    } else {
      throw new Error(`unknown control kind ${kind}`);
    }
    const row = field(path, spec.label, controls, id);
    if (spec.hint) row.title = spec.hint;
    return { row, refresh, path };
  }

  return { el, isObj, clamp, round4, getPath, setPath, deepEqual, diff, merge, parseNumber, toHex, fromHex, toSrgb, fromSrgb, shellQuote, control };
})();
