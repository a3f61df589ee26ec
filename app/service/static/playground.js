// Facet playground: edits a Scene, asks POST /v1/render for the PNG, shows it.
// Plain browser JavaScript, no build step, no dependencies.
"use strict";

(() => {
  const DEBOUNCE_MS = 150; // wait for a pause in the changes...
  const MAX_WAIT_MS = 450; // ...but not longer than this while dragging
  const COMPARE = ["flat", "gouraud", "phong"];
  const LIGHT_PRESETS = [
    { direction: [0.7, 0.3, 0.6], color: [1.0, 0.55, 0.35] },
    { direction: [-0.6, 0.2, 0.5], color: [0.35, 0.55, 1.0] },
    { direction: [0.0, -0.7, 0.6], color: [0.4, 1.0, 0.5] },
    { direction: [0.2, 0.9, -0.4], color: [1.0, 1.0, 0.6] },
  ];

  const $ = (sel, root = document) => root.querySelector(sel);
  const $$ = (sel, root = document) => [...root.querySelectorAll(sel)];
  const root = document.documentElement;

  const state = { mesh: null, scene: null, compare: false };
  let defaults = null; // GET /playground/defaults.json: the server's default scene and limits
  const uploads = new Map(); // hash -> {file, name, info}
  let bindings = []; // {path, refresh} of the fixed controls
  let lightBindings = [];
  let seq = 0; // the newest render request
  let inflight = null; // its AbortController
  let timer = null;
  let firstChange = 0;
  let shownUrls = [];
  let connected = false; // the mesh list loaded (it needs the token when the server has one)
  let appliedToken = null; // the token the page last used
  const { el, isObj, clamp, getPath, setPath, diff, merge, parseNumber, shellQuote, control } = window.FacetUI;

  function authHeaders() {
    const token = $("#api-token").value.trim();
    return token ? { Authorization: `Bearer ${token}` } : {};
  }
  async function getJSON(url) {
    const res = await fetch(url, { headers: authHeaders() });
    if (!res.ok) throw await errorOf(res);
    return res.json();
  }
  async function errorOf(res) {
    try {
      const body = await res.json();
      if (body && typeof body.message === "string") return body;
    } catch (_) {
      /* not JSON */
    }
    return { status: res.status, message: `${res.status} ${res.statusText}`, field: null };
  }

  // An API error body as it is, anything else (a network failure) as one without a field.
  function asError(err) {
    if (err && typeof err.message === "string" && "status" in err) return err;
    return { status: 0, message: `network error: ${err && err.message ? err.message : err}`, field: null };
  }


  const sceneControl = (spec) =>
    control(
      spec,
      () => getPath(state.scene, spec.path),
      (v) => {
        setPath(state.scene, spec.path, v);
        changed(spec.path);
      },
      spec.path,
    );

  const unit = (path, label, hint) => ({ path, label, kind: "range", min: 0, max: 1, step: 0.01, hint });
  const SECTIONS = {
    "rows-material": [
      unit("material.ka", "Ka ambient", "ambient reflection coefficient"),
      unit("material.kd", "Kd diffuse", "diffuse reflection coefficient"),
      unit("material.ks", "Ks specular", "specular reflection coefficient"),
      { path: "material.m", label: "m exponent", kind: "log", min: 0, max: 1e4, boxMax: 1e9, hint: "slider: 0 to 10^4 (log scale); box: up to 10^9" },
      { path: "material.diffuse_color", label: "Od diffuse", kind: "color" },
      { path: "material.specular_color", label: "Os specular", kind: "color" },
    ],
    "rows-lighting": [
      { path: "ambient", label: "Ia ambient", kind: "intensity" },
      { path: "specular_model", label: "Specular", kind: "select", options: ["phong", "blinn"], hint: "phong: (R·V)^m; blinn: (N·H)^m" },
      { path: "viewer", label: "Viewer", kind: "select", options: ["local", "infinite"] },
    ],
    "rows-shading": [
      { path: "shading", label: "Mode", kind: "select", options: ["flat", "gouraud", "phong", "auto"] },
      { path: "error_budget", label: "Error budget", kind: "num", min: 0, hint: "auto: allowed RMSE in 8-bit levels" },
      { path: "normals.weighting", label: "Normals", kind: "select", options: ["mean", "area", "angle"] },
      { path: "normals.crease_angle", label: "Crease angle", kind: "num", min: 0, max: 180, placeholder: "none" },
      { path: "normals.recompute", label: "Recompute", kind: "check", hint: "ignore the normals stored in the file" },
    ],
    "rows-camera": [
      { path: "camera.azimuth", label: "Azimuth", kind: "range", min: -180, max: 180, step: 1 },
      { path: "camera.elevation", label: "Elevation", kind: "range", min: -89, max: 89, step: 1 },
      { path: "camera.zoom", label: "Zoom", kind: "range", min: 0.1, max: 8, step: 0.05, hint: "> 1 zooms in" },
      { path: "camera.fov", label: "FOV", kind: "range", min: 5, max: 120, step: 1 },
      { path: "camera.projection", label: "Projection", kind: "select", options: ["perspective", "orthographic"] },
    ],
    "rows-output": [
      { path: "output.width", label: "Width", kind: "int", min: 1 },
      { path: "output.height", label: "Height", kind: "int", min: 1 },
      { path: "output.samples", label: "Samples", kind: "range", min: 1, max: 8, step: 1, hint: "MSAA samples per pixel" },
      { path: "output.tone", label: "Tone", kind: "select", options: ["clamp", "normalize", "log"] },
      { path: "output.log_k", label: "Log k", kind: "num", min: 0 },
      {
        path: "output.log_white",
        label: "Log white",
        kind: "text",
        parse: (t) => (t.trim() === "max" ? "max" : parseNumber(t)),
        hint: "a number > 0, or max",
      },
      { path: "output.bits", label: "Bits", kind: "select", options: [8, 16] },
      { path: "output.srgb", label: "sRGB", kind: "check" },
      { path: "output.transparent", label: "Transparent", kind: "check" },
      { path: "output.background", label: "Background", kind: "color" },
    ],
  };
  const DEPTH_ROWS = [
    { path: "depth_cue.color", label: "Fade to", kind: "intensity" },
    unit("depth_cue.s_front", "s front"),
    unit("depth_cue.s_back", "s back"),
    { path: "depth_cue.front", label: "Front", kind: "num", step: 0.05 },
    { path: "depth_cue.back", label: "Back", kind: "num", step: 0.05 },
  ];

  function buildControls() {
    bindings = [];
    for (const [id, specs] of Object.entries(SECTIONS)) {
      const box = document.getElementById(id);
      box.replaceChildren();
      for (const spec of specs) {
        const b = sceneControl(spec);
        box.append(b.row);
        bindings.push(b);
      }
    }
    const depth = $("#rows-depth");
    const on = control(
      { label: "Enabled", kind: "check" },
      () => state.scene.depth_cue != null,
      (v) => {
        state.scene.depth_cue = v ? structuredClone(state.scene.depth_cue || defaults.depth_cue) : null;
        if (v) depthRows.forEach((b) => b.refresh());
        syncVisibility();
        changed("depth_cue");
      },
      "depth_cue",
    );
    const depthRows = DEPTH_ROWS.map(sceneControl);
    depth.replaceChildren(on.row, ...depthRows.map((b) => b.row));
    bindings.push(on, ...depthRows.map((b) => ({ ...b, refresh: () => state.scene.depth_cue && b.refresh() })));
    buildLights();
  }

  function syncVisibility() {
    const s = state.scene;
    const show = (path, visible) => $$(`.field[data-path="${path}"]`).forEach((r) => (r.hidden = !visible));
    show("error_budget", s.shading === "auto");
    show("output.log_k", s.output.tone === "log");
    show("output.log_white", s.output.tone === "log");
    for (const spec of DEPTH_ROWS) show(spec.path, s.depth_cue != null);
    $("#rows-shading .field[data-path='shading']").classList.toggle("disabled", state.compare);
  }

  // ------------------------------------------------------------------ lights

  function buildLights() {
    const list = $("#lights");
    list.replaceChildren();
    lightBindings = [];
    state.scene.lights.forEach((light, i) => {
      const at = (key) => `lights[${i}].${key}`;
      const bind = (spec, key) => {
        const b = control(
          spec,
          () => state.scene.lights[i][key],
          (v) => {
            state.scene.lights[i][key] = v;
            changed(at(key));
          },
          at(key),
        );
        lightBindings.push(b);
        return b.row;
      };
      const type = bind({ label: "Type", kind: "select", options: ["directional", "point"] }, "type");
      type.querySelector("select").addEventListener("change", (e) => {
        const next = structuredClone(defaults.lights[e.target.value]);
        next.color = light.color;
        state.scene.lights[i] = next;
        buildLights();
        changed(at("type"));
      });
      const rows = [type];
      if (light.type === "point") {
        rows.push(bind({ label: "Position", kind: "vec3", names: ["x", "y", "z"] }, "position"));
        rows.push(bind({ label: "Attenuation", kind: "vec3", names: ["c1", "c2", "c3"], min: 0, step: 0.05, hint: "f_att = min(1, 1/(c1 + c2 d + c3 d²))" }, "attenuation"));
      } else {
        rows.push(bind({ label: "Direction", kind: "vec3", names: ["x", "y", "z"], hint: "from the surface towards the light" }, "direction"));
      }
      rows.push(bind({ label: "Colour", kind: "intensity" }, "color"));
      const remove = el("button", { type: "button", class: "remove", "aria-label": `remove light ${i + 1}` }, "Remove");
      remove.addEventListener("click", () => {
        state.scene.lights.splice(i, 1);
        buildLights();
        changed("lights");
      });
      const card = el(
        "div",
        { class: "light", "data-path": `lights[${i}]` },
        el("div", { class: "light-head" }, el("strong", {}, `Light ${i + 1}`), remove),
        ...rows,
        el("div", { class: "err", role: "alert" }),
      );
      list.append(card);
    });
    if (!state.scene.lights.length) list.append(el("p", { class: "hint" }, "No lights: ambient only."));
    lightBindings.forEach((b) => b.refresh());
  }

  function addLight() {
    const n = state.scene.lights.length;
    const preset = LIGHT_PRESETS[n % LIGHT_PRESETS.length];
    state.scene.lights.push({ ...structuredClone(defaults.lights.directional), ...structuredClone(preset) });
    buildLights();
    changed("lights");
  }

  // ------------------------------------------------------------------ meshes

  async function loadMeshes() {
    const select = $("#mesh-select");
    const list = await getJSON("/v1/meshes");
    select.replaceChildren();
    const group = el("optgroup", { label: "Built-in" });
    for (const m of list.builtin) {
      group.append(el("option", { value: `builtin:${m.name}`, title: m.description }, `${m.name} (${m.triangles.toLocaleString("en")} triangles)`));
    }
    select.append(group, el("optgroup", { label: "Uploaded", id: "uploaded-group" }));
    const names = list.builtin.map((m) => m.name);
    const wanted = state.mesh && names.includes(state.mesh.name) ? state.mesh.name : names.includes("teapot") ? "teapot" : names[0];
    state.mesh = { kind: "builtin", name: wanted };
    select.value = `builtin:${wanted}`;
    $("#mesh-file").accept = list.formats.map((f) => `.${f}`).join(",");
  }

  function selectMesh(value) {
    const [kind, id] = [value.slice(0, value.indexOf(":")), value.slice(value.indexOf(":") + 1)];
    if (kind === "builtin") {
      state.mesh = { kind, name: id };
      $("#mesh-info").textContent = "";
    } else {
      const u = uploads.get(id);
      state.mesh = { kind: "upload", hash: id, name: u.name, file: u.file };
      showMeshInfo(u.info);
    }
    changed("mesh");
  }

  function showMeshInfo(info) {
    $("#mesh-info").textContent = `${info.name}: ${info.triangles.toLocaleString("en")} triangles, ${info.vertices.toLocaleString("en")} vertices${info.closed ? ", closed" : ""}`;
  }

  async function uploadFile(file, signal) {
    const form = new FormData();
    form.append("mesh", file, file.name);
    const res = await fetch("/v1/meshes", { method: "POST", body: form, headers: authHeaders(), signal });
    if (!res.ok) throw await errorOf(res);
    const info = await res.json();
    uploads.set(info.hash, { file, name: file.name, info });
    return info;
  }

  async function onFileChosen(input) {
    const file = input.files && input.files[0];
    if (!file) return;
    clearErrors();
    $("#mesh-info").textContent = `uploading ${file.name}…`;
    try {
      const info = await uploadFile(file);
      const value = `upload:${info.hash}`;
      if (!$(`option[value="${value}"]`)) {
        $("#uploaded-group").append(el("option", { value }, `${file.name} (${info.triangles.toLocaleString("en")} triangles)`));
      }
      $("#mesh-select").value = value;
      selectMesh(value);
    } catch (err) {
      $("#mesh-info").textContent = "";
      showError({ ...asError(err), field: err.field || "mesh" });
    } finally {
      input.value = "";
    }
  }

  // ------------------------------------------------------------------ the request

  function requestScene(shading) {
    const scene = diff(state.scene, defaults.scene) || {};
    if (shading) scene.shading = shading === defaults.scene.shading ? undefined : shading;
    return JSON.parse(JSON.stringify(scene));
  }

  function renderRequest(scene) {
    // an uploaded mesh is named by its hash (POST /v1/meshes stored it on the server)
    const mesh = state.mesh.kind === "builtin" ? state.mesh.name : state.mesh.hash;
    return { headers: { "Content-Type": "application/json" }, body: JSON.stringify({ mesh, scene }) };
  }

  async function fetchPng(scene, signal) {
    const post = () => {
      const { headers, body } = renderRequest(scene);
      return fetch("/v1/render", { method: "POST", headers: { ...headers, ...authHeaders() }, body, signal });
    };
    let res = await post();
    if (res.status === 404 && state.mesh.kind === "upload") {
      // the server forgot the upload (restart or cache eviction): send the file again
      await uploadFile(state.mesh.file, signal);
      res = await post();
    }
    if (!res.ok) return { error: await errorOf(res) };
    const h = (k) => res.headers.get(k);
    return {
      blob: await res.blob(),
      time: Number(h("X-Render-Time")),
      shading: h("X-Shading"),
      variant: h("X-Variant"),
      samples: h("X-Samples"),
      etag: h("ETag"),
    };
  }

  function curlCommand() {
    if (!state.mesh) return "";
    const url = `${location.origin}/v1/render`;
    const scene = JSON.stringify(requestScene());
    const auth = $("#api-token").value.trim() ? ` \\\n  -H "Authorization: Bearer $FACET_API_TOKEN"` : "";
    if (state.mesh.kind === "builtin") {
      const body = JSON.stringify({ mesh: state.mesh.name, scene: requestScene() });
      return `curl -sS -o facet.png${auth} \\\n  -H 'Content-Type: application/json' \\\n  --data-binary ${shellQuote(body)} \\\n  ${shellQuote(url)}`;
    }
    const name = /[;,"]/.test(state.mesh.name) ? `"${state.mesh.name.replace(/["\\]/g, "\\$&")}"` : state.mesh.name;
    return `curl -sS -o facet.png${auth} \\\n  -F ${shellQuote(`mesh=@${name}`)} \\\n  --form-string ${shellQuote(`scene=${scene}`)} \\\n  ${shellQuote(url)}`;
  }

  function sceneJSON() {
    return JSON.stringify(requestScene(), null, 2) + "\n";
  }

  // ------------------------------------------------------------------ rendering

  function changed(path) {
    if (path === "shading" || path === "output.tone" || path === "depth_cue") syncVisibility();
    $("#request-text").textContent = curlCommand();
    saveHash();
    const now = performance.now();
    if (!firstChange) firstChange = now;
    clearTimeout(timer);
    root.dataset.pending = "1";
    if (now - firstChange >= MAX_WAIT_MS) renderNow();
    else timer = setTimeout(renderNow, DEBOUNCE_MS);
  }

  async function renderNow() {
    clearTimeout(timer);
    timer = null;
    firstChange = 0;
    delete root.dataset.pending;
    if (!state.mesh || !defaults || !connected) return;
    const mine = ++seq;
    root.dataset.requestSeq = String(mine); // the page's state for tests: requestSeq, renderSeq, renderState
    if (inflight) inflight.abort(); // newest request wins
    const ctl = new AbortController();
    inflight = ctl;
    root.dataset.renderState = "busy";
    $("#status").textContent = "rendering…";
    const shadings = state.compare ? COMPARE : [null];
    let results;
    try {
      results = await Promise.all(shadings.map((s) => fetchPng(requestScene(s), ctl.signal)));
    } catch (err) {
      if (err && err.name === "AbortError") return; // a newer request took over
      results = [{ error: asError(err) }];
    }
    if (mine !== seq) return; // stale: only the newest answer is shown
    inflight = null;
    await show(results, shadings, mine);
  }

  async function show(results, shadings, mine) {
    const failed = results.find((r) => r.error);
    clearErrors();
    if (failed) {
      showError(failed.error);
      $("#views").classList.add("stale");
      $("#status").textContent = `error ${failed.error.status}`;
      root.dataset.renderState = "error";
      root.dataset.renderSeq = String(mine);
      return;
    }
    const views = $("#views");
    const urls = results.map((r) => URL.createObjectURL(r.blob));
    const tiles = results.map((r, i) => {
      const img = el("img", { src: urls[i], alt: `${r.shading} shading`, draggable: "false", "data-shading": r.shading, "data-etag": r.etag });
      const caption = el("figcaption", {}, el("strong", {}, r.shading), ` ${(r.time * 1000).toFixed(1)} ms`, el("span", { class: "variant", title: r.variant }, r.variant));
      return el("figure", { class: "tile" }, img, caption);
    });
    await Promise.all(tiles.map((t) => t.querySelector("img").decode().catch(() => undefined)));
    if (mine !== seq) {
      urls.forEach((u) => URL.revokeObjectURL(u));
      return;
    }
    views.replaceChildren(...tiles);
    views.className = `views ${shadings.length > 1 ? "compare" : "single"}`;
    shownUrls.forEach((u) => URL.revokeObjectURL(u));
    shownUrls = urls;
    const total = results.reduce((s, r) => s + r.time, 0);
    const r = results[results.length - 1];
    $("#status").replaceChildren(
      el("span", { id: "render-time", title: "X-Render-Time" }, `${results.length > 1 ? "total " : ""}${(total * 1000).toFixed(1)} ms`),
      " · ",
      el("span", { id: "render-shading" }, results.map((x) => x.shading).join(" / ")),
      " · ",
      el("span", { id: "render-variant", title: "shader variant" }, r.variant),
    );
    root.dataset.renderState = "ok";
    root.dataset.renderSeq = String(mine);
  }

  // ------------------------------------------------------------------ errors

  function normField(f) {
    if (!f) return "";
    return f.replace(/^scene(\.|$)/, "").replace(/(lights\[\d+\])\.(point|directional)\b/, "$1");
  }
  function fieldElement(path) {
    if (!path) return null;
    let best = null;
    for (const node of $$("[data-path]")) {
      if (!node.querySelector(":scope > .err")) continue;
      const p = node.dataset.path;
      const hit = path === p || path.startsWith(`${p}.`) || path.startsWith(`${p}[`);
      if (hit && (!best || p.length > best.dataset.path.length)) best = node;
    }
    return best;
  }
  function showError(err) {
    const target = fieldElement(normField(err.field));
    if (target) {
      const box = target.querySelector(":scope > .err");
      box.textContent = err.message;
      target.classList.add("invalid");
      for (let d = target.closest("details"); d; d = d.parentElement.closest("details")) d.open = true;
    } else {
      const banner = $("#general-error");
      banner.textContent = `${err.status ? err.status + ": " : ""}${err.message}`;
      banner.hidden = false;
    }
  }
  function clearErrors() {
    $$(".invalid").forEach((n) => n.classList.remove("invalid"));
    $$(".err").forEach((n) => (n.textContent = ""));
    $("#general-error").hidden = true;
    $("#views").classList.remove("stale");
  }

  // ------------------------------------------------------------------ camera by mouse

  function orbit() {
    const views = $("#views");
    let drag = null;
    views.addEventListener("pointerdown", (e) => {
      if (e.button !== 0) return;
      drag = { x: e.clientX, y: e.clientY };
      views.setPointerCapture(e.pointerId);
      views.classList.add("dragging");
    });
    views.addEventListener("pointermove", (e) => {
      if (!drag) return;
      const cam = state.scene.camera;
      const dx = e.clientX - drag.x;
      const dy = e.clientY - drag.y;
      if (!dx && !dy) return;
      drag = { x: e.clientX, y: e.clientY };
      let az = (Number(cam.azimuth) || 0) - dx * 0.5;
      az = ((((az + 180) % 360) + 360) % 360) - 180;
      cam.azimuth = Math.round(az * 10) / 10;
      cam.elevation = Math.round(clamp((Number(cam.elevation) || 0) + dy * 0.5, -89, 89) * 10) / 10;
      refresh("camera.");
      changed("camera");
    });
    const end = () => {
      drag = null;
      views.classList.remove("dragging");
    };
    views.addEventListener("pointerup", end);
    views.addEventListener("pointercancel", end);
    views.addEventListener(
      "wheel",
      (e) => {
        e.preventDefault();
        const cam = state.scene.camera;
        const z = (Number(cam.zoom) || 1) * Math.exp(-e.deltaY * 0.0015);
        cam.zoom = Math.round(clamp(z, 0.05, 50) * 1000) / 1000;
        refresh("camera.");
        changed("camera");
      },
      { passive: false },
    );
  }

  function refresh(prefix = "") {
    bindings.filter((b) => b.path.startsWith(prefix)).forEach((b) => b.refresh());
  }

  // ------------------------------------------------------------------ copy, link, start

  async function copy(text, what) {
    let ok = false;
    try {
      await navigator.clipboard.writeText(text);
      ok = true;
    } catch (_) {
      const ta = el("textarea", { class: "offscreen" });
      ta.value = text;
      document.body.append(ta);
      ta.select();
      try {
        ok = document.execCommand("copy");
      } catch (_) {
        ok = false;
      }
      ta.remove();
    }
    $("#request-text").textContent = text;
    $("#copy-note").textContent = ok ? `${what} copied` : "copy failed: select the text below";
    root.dataset.copied = what;
  }

  function saveHash() {
    if (state.mesh && state.mesh.kind === "builtin") {
      const data = { mesh: state.mesh.name, scene: requestScene(), compare: state.compare || undefined };
      history.replaceState(null, "", `#${encodeURIComponent(JSON.stringify(data))}`);
    }
  }
  function loadHash() {
    if (location.hash.length < 2) return;
    try {
      const data = JSON.parse(decodeURIComponent(location.hash.slice(1)));
      if (isObj(data.scene)) state.scene = merge(defaults.scene, data.scene);
      if (data.scene && data.scene.lights) state.scene.lights = structuredClone(data.scene.lights);
      if (typeof data.mesh === "string") state.mesh = { kind: "builtin", name: data.mesh };
      state.compare = !!data.compare;
    } catch (_) {
      /* a hand-edited link: start from the defaults */
    }
  }

  // The mesh list (GET /v1/meshes) needs the token when the server has one (the page, its assets
  // and defaults.json do not): without it the page asks for the token and waits for it.
  async function connect() {
    try {
      await loadMeshes();
    } catch (err) {
      const e = asError(err);
      showError(e);
      $("#status").textContent = e.status === 401 ? "API token required" : "not connected";
      root.dataset.renderState = "error";
      if (e.status === 401) $("#api-token").focus();
      return;
    }
    connected = true;
    clearErrors();
    $("#request-text").textContent = curlCommand();
    renderNow();
  }

  function applyToken() {
    const value = $("#api-token").value.trim();
    if (value === appliedToken) return;
    appliedToken = value;
    sessionStorage.setItem("facet-token", value);
    if (connected) changed("authorization");
    else connect();
  }

  async function main() {
    const token = $("#api-token");
    token.value = sessionStorage.getItem("facet-token") || "";
    appliedToken = token.value.trim();
    try {
      defaults = await getJSON("/playground/defaults.json");
      state.scene = structuredClone(defaults.scene);
      state.scene.output.width = 480;
      state.scene.output.height = 480;
      loadHash();
      $("#compare").checked = state.compare;
      buildControls();
      refresh();
      syncVisibility();
    } catch (err) {
      showError(asError(err));
      $("#status").textContent = "not connected";
      root.dataset.renderState = "error";
      return;
    }
    $("#mesh-select").addEventListener("change", (e) => selectMesh(e.target.value));
    $("#mesh-file").addEventListener("change", (e) => onFileChosen(e.target));
    $("#add-light").addEventListener("click", addLight);
    $("#reset-camera").addEventListener("click", () => {
      state.scene.camera = structuredClone(defaults.scene.camera);
      refresh("camera.");
      changed("camera");
    });
    $("#compare").addEventListener("change", (e) => {
      state.compare = e.target.checked;
      syncVisibility();
      changed("compare");
    });
    $("#connection").addEventListener("submit", (e) => {
      e.preventDefault(); // Enter in the token field
      applyToken();
    });
    token.addEventListener("change", applyToken);
    $("#copy-curl").addEventListener("click", () => copy(curlCommand(), "curl command"));
    $("#copy-json").addEventListener("click", () => copy(sceneJSON(), "JSON scene"));
    orbit();
    await connect();
  }

  document.addEventListener("DOMContentLoaded", main);
})();
