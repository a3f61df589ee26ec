// Facet playground: edits a Scene, asks POST /v1/render for the image (PNG unless output.format
// names another: the page's fetch sends Accept */*), shows it.
// Plain browser JavaScript, no build step, no dependencies.
//
// The scene starts from a preset (defaults.json's "preset", the studio look) or from none (the
// lecture's look). state.scene holds every field as the service resolves it, so the controls show
// what is rendered; a request sends the preset's name and only the fields that differ from that
// preset's scene, which win over the preset (app/scene/presets.py).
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
  const uploads = new Map(); // hash -> {file, siblings: [{name, file}], name, info}
  const RIG = ["lights", "ambient"]; // a preset's light rig: edited, it makes the look "custom"
  const FORM_FIELDS = ["mesh", "scene", "format", "sheet"]; // multipart names a sibling cannot take
  let bindings = []; // {path, refresh} of the fixed controls
  let lightBindings = [];
  let partViews = []; // the parts' swatches: refreshed on every change (the scene's material fills them)
  let seq = 0; // the newest render request
  let inflight = null; // its AbortController
  let timer = null;
  let firstChange = 0;
  let shownUrls = [];
  let connected = false; // the mesh list loaded (it needs the token when the server has one)
  let appliedToken = null; // the token the page last used
  const { el, isObj, clamp, round4, getPath, setPath, deepEqual, diff, merge, parseNumber, toHex, fromHex, toSrgb, fromSrgb, shellQuote, control } =
    window.FacetUI;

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
    "rows-source": [
      {
        path: "material.source",
        label: "Materials",
        kind: "select",
        options: ["file", "scene"],
        titles: { file: "the file's own materials (the Material section fills what it leaves out)", scene: "the Material section everywhere" },
        hint: "file: the mesh file's own materials; scene: the Material section's values everywhere",
      },
    ],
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
      {
        path: "normals.crease_angle",
        label: "Crease angle",
        kind: "optnum",
        min: 0,
        max: 180,
        step: 1,
        placeholder: "none",
        noneLabel: "none",
        noneHint: "the lecture's plain average of the face normals across every edge (crease_angle null)",
        fallback: () => defaults.crease_angle,
        hint: "degrees: edges sharper than this stay hard; none: the lecture's plain average",
      },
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
      { path: "output.tone", label: "Tone", kind: "select", options: ["clamp", "fit", "normalize", "log"], hint: "fit: the coefficients scaled so that nothing can clip" },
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
      {
        path: "output.format",
        label: "Format",
        kind: "select",
        options: ["", "png", "webp", "avif", "jpeg"],
        labels: { "": "auto (Accept)" },
        parse: (v) => v || null,
        hint: "auto: the browser's Accept picks (a page's fetch sends */*: PNG, the exact pixels the shading modes are compared by); webp, avif, jpeg: a fraction of the bytes, lossy",
      },
      { path: "output.quality", label: "Quality", kind: "int", min: 1, max: 100, placeholder: "default", hint: "webp, avif, jpeg: 1-100 (empty: the format's default)" },
      { path: "output.lossless", label: "Lossless", kind: "check", hint: "webp: the same pixels as the PNG" },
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
    const parts = meshParts();
    $("#mesh-parts").hidden = !parts.length;
    $("#parts-list").classList.toggle("scene-source", s.material.source === "scene");
    const hint = $("#material-hint");
    hint.hidden = !parts.length;
    hint.textContent =
      s.material.source === "scene"
        ? "Materials: scene. These values are used for every part (the file's are ignored; a part's own swatch still overrides its colour)."
        : "Materials: file. The parts keep the values their file gives; these fill in what it leaves out.";
  }

  // ------------------------------------------------------------------ the preset (the look)

  // The scene a preset resolves to (null: no preset, the lecture's defaults).
  const presetScene = (name) => (name ? defaults.presets[name].scene : defaults.scene);
  const base = () => presetScene(state.scene.preset);

  // "lecture" (no preset), the preset's name, or "custom": the preset with the user's own lights.
  function presetMode() {
    const name = state.scene.preset;
    if (!name) return "lecture";
    const b = presetScene(name);
    return RIG.some((k) => !deepEqual(state.scene[k], b[k])) ? "custom" : name;
  }

  function buildPresetControl() {
    const select = $("#preset");
    select.replaceChildren();
    for (const [name, p] of Object.entries(defaults.presets)) {
      select.append(el("option", { value: name, title: p.description }, p.label));
    }
    select.append(el("option", { value: "lecture", title: defaults.lecture.description }, defaults.lecture.label));
    const first = Object.values(defaults.presets)[0];
    select.append(el("option", { value: "custom", disabled: true, title: "the preset with your lights" }, `${first ? first.label : "Preset"}, your lights`));
  }

  function refreshPreset() {
    const mode = presetMode();
    $("#preset").value = mode;
    const name = state.scene.preset;
    const described = name ? defaults.presets[name] : defaults.lecture;
    $("#preset-hint").textContent = described.description;
    const custom = $("#preset-custom");
    custom.hidden = mode !== "custom";
    if (name) {
      $("#preset-restore").textContent = `Use the ${defaults.presets[name].label.toLowerCase()} lights`;
    }
  }

  // A preset's look, keeping what the user set (it wins over any preset) except the light rig:
  // the light editor shows the chosen preset's lights.
  function setPreset(mode) {
    const next = mode === "lecture" ? null : mode;
    if (next !== null && !defaults.presets[next]) return;
    const kept = diff(state.scene, base()) || {};
    for (const k of [...RIG, "preset"]) delete kept[k];
    state.scene = merge(presetScene(next), kept);
    state.scene.preset = next;
    buildLights();
    refresh();
    syncVisibility();
    changed("preset");
  }

  function restoreRig() {
    const b = base();
    for (const k of RIG) state.scene[k] = structuredClone(b[k]);
    buildLights();
    refresh();
    changed("lights");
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
  }

  function selectMesh(value) {
    const [kind, id] = [value.slice(0, value.indexOf(":")), value.slice(value.indexOf(":") + 1)];
    const before = state.mesh && (state.mesh.hash || state.mesh.name);
    if (kind === "builtin") {
      state.mesh = { kind, name: id };
    } else {
      const u = uploads.get(id);
      state.mesh = { kind: "upload", hash: id, name: u.name, file: u.file, siblings: u.siblings };
    }
    if ((state.mesh.hash || state.mesh.name) !== before) state.scene.parts = {}; // overrides belong to a mesh
    showMeshInfo();
    syncVisibility();
    changed("mesh");
  }

  // The parts of the mesh shown (GET /v1/meshes/{hash}); built-ins have none.
  function meshParts() {
    if (!state.mesh || state.mesh.kind !== "upload") return [];
    const u = uploads.get(state.mesh.hash);
    return (u && u.info.parts) || [];
  }

  function showMeshInfo() {
    const info = state.mesh && state.mesh.kind === "upload" ? uploads.get(state.mesh.hash).info : null;
    const notes = $("#mesh-notes");
    if (!info) {
      $("#mesh-info").textContent = "";
      $("#parts-list").replaceChildren();
      partViews = [];
      notes.replaceChildren();
      notes.hidden = true;
      return;
    }
    const u = uploads.get(state.mesh.hash);
    const extra = u.siblings.length ? ` · with ${u.siblings.map((x) => x.name).join(", ")}` : "";
    $("#mesh-info").textContent = `${info.name}: ${info.triangles.toLocaleString("en")} triangles, ${info.vertices.toLocaleString("en")} vertices${info.closed ? ", closed" : ""}${extra}`;
    buildParts(info.parts || []);
    notes.replaceChildren(...(info.notes || []).map((n) => el("li", {}, n)));
    notes.hidden = !(info.notes || []).length;
  }

  const linearToHex = (rgb) => toHex(rgb.map((c) => toSrgb(clamp(Number(c) || 0, 0, 1))));
  const hexToLinear = (hex) => fromHex(hex).map((c) => round4(fromSrgb(c)));
  const rgbText = (rgb) => rgb.map((c) => round4(c)).join(", ");

  // One row per part: a swatch, its name and its triangle count. The swatch is the part's
  // diffuse colour as drawn, Cd = Kd·Od (an MTL's Kd), from the file, the scene's material where
  // the file gives none (or everywhere with source "scene"), or the user's override; picking a
  // colour overrides the part through the scene's `parts` by the MTL rule: kd = max, Od = colour / kd.
  function buildParts(parts) {
    const list = $("#parts-list");
    list.replaceChildren();
    partViews = [];
    for (const part of parts) {
      const override = () => state.scene.parts[part.name] || {};
      const swatch = el("input", { type: "color", class: "swatch", "aria-label": `${part.name} colour` });
      const reset = el("button", { type: "button", class: "part-reset", title: "back to the file's colour", "aria-label": `reset ${part.name}` }, "reset");
      const show = () => {
        const o = override();
        const file = state.scene.material.source === "file";
        const mat = state.scene.material;
        const kd = o.kd ?? (file ? part.kd : null) ?? mat.kd;
        const od = o.diffuse_color ?? (file ? part.diffuse_color : null) ?? mat.diffuse_color;
        const cd = od.map((c) => kd * c);
        swatch.value = linearToHex(cd);
        const mine = o.kd != null || o.diffuse_color != null;
        const what = mine ? "your colour" : file && part.diffuse_color ? "the file's" : file ? "the file gives none: the scene's" : "material source scene: the scene's";
        swatch.title = `diffuse colour Kd·Od, ${what}: linear ${rgbText(cd)}${part.corner_colors ? ", times its vertex colours" : ""}`;
        item.classList.toggle("unset", !mine && !(file && part.diffuse_color));
        item.classList.toggle("overridden", mine);
        reset.hidden = !mine;
      };
      swatch.addEventListener("input", () => {
        const c = hexToLinear(swatch.value);
        const k = Math.max(...c);
        const next = { ...override(), kd: round4(k) };
        if (k > 0) next.diffuse_color = c.map((x) => round4(x / k));
        state.scene.parts = { ...state.scene.parts, [part.name]: next };
        show();
        changed(`parts.${part.name}`);
      });
      reset.addEventListener("click", () => {
        const { [part.name]: dropped, ...rest } = state.scene.parts;
        const left = { ...dropped };
        delete left.kd;
        delete left.diffuse_color;
        state.scene.parts = Object.keys(left).length ? { ...rest, [part.name]: left } : rest;
        show();
        changed(`parts.${part.name}`);
      });
      const count = `${part.triangles.toLocaleString("en")} triangle${part.triangles === 1 ? "" : "s"}`;
      const item = el(
        "li",
        { class: `part${part.corner_colors ? " corners" : ""}`, "data-part": part.name, "data-path": `parts.${part.name}` },
        swatch,
        el("span", { class: "part-name", title: part.name }, part.name),
        el("span", { class: "part-count" }, count),
        reset,
        el("div", { class: "err", role: "alert" }),
      );
      list.append(item);
      partViews.push(show);
      show();
    }
  }

  const extOf = (name) => (name.includes(".") ? name.slice(name.lastIndexOf(".") + 1).toLowerCase() : "");
  const baseName = (name) => name.slice(name.lastIndexOf("/") + 1);
  function decoded(uri) {
    try {
      return decodeURIComponent(uri);
    } catch (_) {
      return uri;
    }
  }

  // The names the mesh gives its other files (an OBJ's mtllib lines, a .gltf's buffer URIs), so a
  // file chosen as "parts.mtl" goes as the part the mesh asks for ("materials/parts.mtl" if so).
  async function referencedNames(mesh) {
    const kind = extOf(mesh.name);
    const names = [];
    if (kind === "obj") {
      for (const m of (await mesh.text()).matchAll(/^[ \t]*mtllib[ \t]+([^\r\n]*)/gm)) {
        const rest = m[1].trim();
        if (rest) names.push(rest, ...rest.split(/\s+/));
      }
    } else if (kind === "gltf") {
      try {
        const doc = JSON.parse(await mesh.text());
        for (const b of Array.isArray(doc.buffers) ? doc.buffers : []) {
          if (b && typeof b.uri === "string" && !b.uri.startsWith("data:")) names.push(decoded(b.uri));
        }
      } catch (_) {
        /* not JSON: the server says what is wrong */
      }
    }
    return names;
  }

  async function siblingParts(mesh, others) {
    const names = await referencedNames(mesh);
    return others.map((file) => ({ name: names.find((n) => baseName(n) === file.name) || file.name, file }));
  }

  // Which of the chosen files is the mesh: the one with a mesh format's extension (or a lone file
  // without one, which the server sniffs); every other file goes with it as a named part.
  function splitFiles(files) {
    const formats = defaults.formats;
    const meshes = files.filter((f) => formats.includes(extOf(f.name)));
    const names = files.map((f) => f.name).join(", ");
    if (meshes.length > 1) throw { status: 0, field: "upload", message: `one mesh at a time: ${meshes.map((f) => f.name).join(", ")} are all meshes` };
    if (!meshes.length && !(files.length === 1 && !extOf(files[0].name))) {
      throw { status: 0, field: "upload", message: `no mesh among ${names}: Facet reads ${formats.map((f) => "." + f).join(", ")}` };
    }
    const mesh = meshes[0] || files[0];
    const others = files.filter((f) => f !== mesh);
    return { mesh, others };
  }

  async function uploadFile(file, siblings, signal) {
    const form = new FormData();
    form.append("mesh", file, file.name);
    for (const s of siblings) form.append(s.name, s.file, s.file.name);
    const res = await fetch("/v1/meshes", { method: "POST", body: form, headers: authHeaders(), signal });
    if (!res.ok) throw await errorOf(res);
    const info = await res.json();
    // the parts with their materials and the notes, as the service lists them
    const full = await getJSON(`/v1/meshes/${encodeURIComponent(info.hash)}`).catch(() => info);
    uploads.set(info.hash, { file, siblings, name: file.name, info: full });
    return full;
  }

  async function onFiles(list) {
    const files = [...(list || [])];
    if (!files.length) return;
    clearErrors();
    try {
      const { mesh, others } = splitFiles(files);
      const siblings = await siblingParts(mesh, others);
      const taken = siblings.find((s) => FORM_FIELDS.includes(s.name));
      if (taken) throw { status: 0, field: "upload", message: `a file cannot be sent as '${taken.name}': that name is the request's own` };
      $("#mesh-info").textContent = `uploading ${mesh.name}${others.length ? ` with ${others.map((f) => f.name).join(", ")}` : ""}…`;
      const info = await uploadFile(mesh, siblings);
      const value = `upload:${info.hash}`;
      if (!$(`option[value="${value}"]`)) {
        const label = `${mesh.name}${others.length ? ` +${others.length}` : ""} (${info.triangles.toLocaleString("en")} triangles)`;
        $("#uploaded-group").append(el("option", { value }, label));
      }
      $("#mesh-select").value = value;
      selectMesh(value);
    } catch (err) {
      showMeshInfo();
      showError({ ...asError(err), field: err.field || "upload" });
    }
  }

  async function onFileChosen(input) {
    try {
      await onFiles(input.files);
    } finally {
      input.value = "";
    }
  }

  // Files dropped anywhere on the page upload like the file input's.
  function dropFiles() {
    const hint = $("#drop-hint");
    let depth = 0;
    const hasFiles = (e) => e.dataTransfer && [...e.dataTransfer.types].includes("Files");
    document.addEventListener("dragenter", (e) => {
      if (!hasFiles(e)) return;
      depth += 1;
      hint.hidden = false;
    });
    document.addEventListener("dragleave", () => {
      depth = Math.max(0, depth - 1);
      if (!depth) hint.hidden = true;
    });
    document.addEventListener("dragover", (e) => {
      if (!hasFiles(e)) return;
      e.preventDefault();
      e.dataTransfer.dropEffect = "copy";
    });
    document.addEventListener("drop", (e) => {
      if (!hasFiles(e)) return;
      e.preventDefault();
      depth = 0;
      hint.hidden = true;
      onFiles(e.dataTransfer.files);
    });
  }

  // ------------------------------------------------------------------ the request

  // The preset's name and what differs from its scene (the service fills in the rest, so the
  // request stays short and renders the very same scene); without a preset, what differs from the
  // lecture's defaults.
  function requestScene(shading) {
    const b = base();
    const changes = diff(state.scene, b) || {};
    delete changes.preset;
    const scene = state.scene.preset ? { preset: state.scene.preset, ...changes } : changes;
    if (shading) scene.shading = shading === b.shading ? undefined : shading;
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
      await uploadFile(state.mesh.file, state.mesh.siblings || [], signal);
      res = await post();
    }
    if (!res.ok) return { error: await errorOf(res) };
    const h = (k) => res.headers.get(k);
    const blob = await res.blob();
    return {
      blob,
      type: h("Content-Type"),
      bytes: blob.size,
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
    const out = `facet.${{ webp: "webp", avif: "avif", jpeg: "jpg" }[state.scene.output.format] || "png"}`;
    const auth = $("#api-token").value.trim() ? ` \\\n  -H "Authorization: Bearer $FACET_API_TOKEN"` : "";
    if (state.mesh.kind === "builtin") {
      const body = JSON.stringify({ mesh: state.mesh.name, scene: requestScene() });
      return `curl -sS -o ${out}${auth} \\\n  -H 'Content-Type: application/json' \\\n  --data-binary ${shellQuote(body)} \\\n  ${shellQuote(url)}`;
    }
    // -F NAME=@FILE: curl reads FILE (in the folder the command runs in) and sends it as the part
    // NAME; the mesh as "mesh", each sibling under the name the mesh gives it
    const file = (n) => (/[;,"]/.test(n) ? `"${n.replace(/["\\]/g, "\\$&")}"` : n);
    const parts = [["mesh", state.mesh.file ? state.mesh.file.name : state.mesh.name], ...(state.mesh.siblings || []).map((x) => [x.name, x.file.name])];
    const forms = parts.map(([part, n]) => ` \\\n  -F ${shellQuote(`${part}=@${file(n)}`)}`).join("");
    return `curl -sS -o ${out}${auth}${forms} \\\n  --form-string ${shellQuote(`scene=${scene}`)} \\\n  ${shellQuote(url)}`;
  }

  function sceneJSON() {
    return JSON.stringify(requestScene(), null, 2) + "\n";
  }

  // ------------------------------------------------------------------ rendering

  function changed(path) {
    if (path === "shading" || path === "output.tone" || path === "depth_cue" || path === "material.source") syncVisibility();
    refreshPreset();
    partViews.forEach((show) => show());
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
      " · ",
      el("span", { id: "render-format", title: "Content-Type and size of the image" }, `${r.type} ${(r.bytes / 1024).toFixed(1)} KiB`),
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
      // a link's scene is a request's: without a preset it is the lecture's look (older links too)
      if (isObj(data.scene)) {
        const name = defaults.presets[data.scene.preset] ? data.scene.preset : null;
        state.scene = merge(presetScene(name), data.scene);
        state.scene.preset = name;
        if (data.scene.lights) state.scene.lights = structuredClone(data.scene.lights);
      }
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
      state.scene = structuredClone(presetScene(defaults.preset)); // the studio look by default
      state.scene.output.width = 480;
      state.scene.output.height = 480;
      loadHash();
      $("#compare").checked = state.compare;
      $("#upload-hint").textContent = `A mesh (${defaults.formats.map((f) => "." + f).join(", ")}) and the files it names (an OBJ's .mtl, a .gltf's .bin), chosen together or dropped on the page.`;
      buildPresetControl();
      buildControls();
      refreshPreset();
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
    $("#preset").addEventListener("change", (e) => setPreset(e.target.value));
    $("#preset-restore").addEventListener("click", restoreRig);
    dropFiles();
    $("#add-light").addEventListener("click", addLight);
    $("#reset-camera").addEventListener("click", () => {
      state.scene.camera = structuredClone(base().camera); // the preset's view (iso for studio)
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
