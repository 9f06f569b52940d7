// dmpseg page: upload a recording, watch the job, inspect the result, manage a library.
// Plain browser JavaScript, no dependencies. Every API call carries the API key when one
// is set; errors are shown as the problem document's title and detail.
"use strict";

const KEY_STORAGE = "dmpseg-api-key";
const POLL_MS = 300;
const $ = (id) => document.getElementById(id);

const state = {
  key: localStorage.getItem(KEY_STORAGE) || "",
  recording: null, // the POST /recordings answer for the chosen file
  job: null, // the last finished segmentation
  names: new Map(), // primitive id -> current name in the selected library
  thumbs: [], // object URLs of the thumbnails shown, released on the next listing
  plot: "", // object URL of the plot shown
};

class Problem extends Error {
  constructor(doc) {
    super(doc.detail || doc.title);
    this.title = doc.title || "Error";
    this.detail = doc.detail || "";
    this.status = doc.status || 0;
  }
}

/** fetch with the key; a non-2xx answer becomes a Problem (401 also asks for a key). */
async function api(path, options = {}) {
  const headers = new Headers(options.headers || {});
  if (state.key) headers.set("Authorization", `Bearer ${state.key}`);
  let response;
  try {
    response = await fetch(path, { ...options, headers });
  } catch (err) {
    throw new Problem({ title: "Network error", detail: String(err.message || err) });
  }
  if (response.ok) return response;
  let doc;
  try {
    doc = await response.json();
  } catch {
    doc = { title: `HTTP ${response.status}`, detail: response.statusText };
  }
  if (response.status === 401) showKeyPanel();
  throw new Problem({ status: response.status, ...doc });
}

const getJson = async (path, options) => (await api(path, options)).json();
const sendJson = (path, method, body) =>
  getJson(path, { method, headers: { "content-type": "application/json" }, body: JSON.stringify(body) });

function showError(err) {
  const problem = err instanceof Problem ? err : new Problem({ title: "Error", detail: String(err) });
  $("error-title").textContent = problem.title;
  $("error-detail").textContent = problem.detail;
  $("error").hidden = false;
}

function clearError() {
  $("error").hidden = true;
}

/** Run an async UI action, showing any failure in the error box. */
function guarded(action) {
  return async (event) => {
    if (event && event.preventDefault) event.preventDefault();
    clearError();
    try {
      await action(event);
    } catch (err) {
      showError(err);
    }
  };
}

/** An image fetched with the key (an <img src> cannot send headers), as an object URL. */
async function imageUrl(path) {
  const blob = await (await api(path)).blob();
  return URL.createObjectURL(blob);
}

function el(tag, props = {}, children = []) {
  const node = Object.assign(document.createElement(tag), props);
  for (const child of children) node.append(child);
  return node;
}

// --- API key -----------------------------------------------------------------------

function showKeyPanel() {
  $("key-panel").hidden = false;
  $("app").hidden = true;
}

async function useKey(event) {
  state.key = $("api-key").value.trim();
  localStorage.setItem(KEY_STORAGE, state.key);
  await start();
}

function forgetKey() {
  state.key = "";
  localStorage.removeItem(KEY_STORAGE);
  location.reload();
}

// --- libraries and primitives ------------------------------------------------------

const library = () => $("library").value;

async function loadLibraries() {
  const { items } = await getJson("/libraries");
  const select = $("library");
  const previous = select.value;
  select.replaceChildren(
    ...items.map((lib) => el("option", { value: lib.name, textContent: `${lib.name} (${lib.dof} DOF)` })),
  );
  if (items.some((lib) => lib.name === previous)) select.value = previous;
  await loadPrimitives();
}

async function loadPrimitives() {
  const list = $("primitives");
  if (!library()) {
    list.replaceChildren(el("li", { className: "muted", textContent: "no libraries yet" }));
    return;
  }
  $("library-title").textContent = library();
  const { items } = await getJson(`/libraries/${encodeURIComponent(library())}/primitives?limit=1000`);
  state.names = new Map(items.map((p) => [p.id, p.name]));
  for (const url of state.thumbs.splice(0)) URL.revokeObjectURL(url);
  list.replaceChildren(...items.map(primitiveCard));
  if (!items.length) list.append(el("li", { className: "muted", textContent: "no primitives" }));
  await Promise.all(items.map((p) => loadThumbnail(p)));
}

/** "trained from 10 (1.0–1.5 s), residual 0.012, 0.015" (or nothing without demonstrations). */
function describeDemonstrations(p) {
  const d = p.demonstrations;
  if (!d) return "";
  const cycles = p.kind === "rhythmic" ? `, ${d.repetitions.join("/")} cycles` : "";
  return `${d.n} demonstration(s), ${d.duration.min.toFixed(2)}–${d.duration.max.toFixed(2)} s${cycles}` +
    ` · residual ${d.residual.map((r) => r.toFixed(3)).join(", ")}`;
}

function primitiveCard(p) {
  const remove = el("button", { type: "button", className: "danger", textContent: "delete" });
  remove.addEventListener("click", guarded(() => deletePrimitive(p)));
  return el("li", { className: "card", id: `primitive-${p.id}` }, [
    el("img", { className: "thumb", alt: `plot of ${p.name}` }),
    el("div", { className: "name", textContent: p.name }),
    el("div", { className: "muted kind", textContent: `#${p.id} · ${p.origin} · ${p.kind}` }),
    el("div", { className: "muted demonstrations", textContent: describeDemonstrations(p) }),
    remove,
  ]);
}

async function loadThumbnail(p) {
  const img = document.querySelector(`#primitive-${p.id} img`);
  try {
    const url = await imageUrl(`/libraries/${encodeURIComponent(library())}/primitives/${p.id}/plot.png`);
    state.thumbs.push(url);
    img.src = url;
  } catch (err) {
    img.alt = `no plot: ${err.title || err}`;
  }
}

async function deletePrimitive(p) {
  if (!confirm(`Delete primitive "${p.name}" from ${library()}?`)) return;
  await api(`/libraries/${encodeURIComponent(library())}/primitives/${p.id}`, { method: "DELETE" });
  await loadPrimitives();
}

// The reading fields (max_gap, split, time_range) and, for a job, the segment window.
function appendReading(form, withWindow) {
  const value = (id) => $(id).value.trim();
  if (value("max-gap")) form.append("max_gap", value("max-gap"));
  if ($("split").checked) form.append("split", "true");
  if (value("range-start") || value("range-end")) {
    form.append("time_range", `${value("range-start") || 0},${value("range-end")}`);
  }
  if (!withWindow) return;
  if (value("min-duration")) form.append("min_duration", value("min-duration"));
  if (value("max-duration")) form.append("max_duration", value("max-duration"));
}

async function addPrimitive() {
  const form = new FormData();
  form.append("name", $("primitive-name").value.trim());
  form.append("kind", $("primitive-kind").value);
  appendReading(form, false);
  for (const file of $("demonstrations").files) form.append("demonstrations", file);
  await getJson(`/libraries/${encodeURIComponent(library())}/primitives`, { method: "POST", body: form });
  $("add-primitive").reset();
  await loadPrimitives();
}

// --- recording and segmentation ----------------------------------------------------

async function chooseFile(file) {
  state.recording = null;
  $("segment-button").disabled = true;
  $("stream-row").hidden = true;
  $("drop-text").textContent = `${file.name} — drop or choose another file to replace it`;
  $("recording-info").textContent = "reading…";
  const form = new FormData();
  form.append("file", file, file.name);
  let info;
  try {
    info = await getJson("/recordings", { method: "POST", body: form });
  } catch (err) {
    $("recording-info").textContent = "";
    throw err;
  }
  state.recording = info;
  const streams = info.streams || [];
  const describe = (s) => `${s.name}: ${s.dof} DOF, ${s.n_samples} samples at ${Math.round(s.sample_rate)} Hz`;
  $("recording-info").textContent =
    `${info.format.toUpperCase()}, ${streams.length} stream(s)` +
    (streams.length === 1 ? ` — ${describe(streams[0])}` : "") +
    (info.warnings && info.warnings.length ? ` · ${info.warnings.join("; ")}` : "");
  $("stream").replaceChildren(...streams.map((s) => el("option", { value: s.name, textContent: describe(s) })));
  $("stream-row").hidden = streams.length < 2;
  $("segment-button").disabled = false;
}

async function segment() {
  if (!state.recording) throw new Problem({ title: "No recording", detail: "choose a file first" });
  const form = new FormData();
  form.append("recording", state.recording.id);
  form.append("library", library());
  form.append("method", $("method").value);
  form.append("search", $("search").value);
  form.append("learn", $("learn").checked ? "true" : "false");
  if ($("min-confidence").value.trim()) form.append("min_confidence", $("min-confidence").value.trim());
  appendReading(form, true);
  if ((state.recording.streams || []).length > 1) {
    form.append(state.recording.format === "mcap" ? "topic" : "body", $("stream").value);
  }
  $("segment-button").disabled = true;
  try {
    const accepted = await getJson("/segmentations", { method: "POST", body: form });
    const job = await poll(`/segmentations/${accepted.id}`);
    if (job.status === "failed") throw new Problem(job.error || { title: "Segmentation failed" });
    state.job = job;
    await loadPrimitives(); // learned primitives were added to the library
    await showResult();
  } finally {
    $("segment-button").disabled = false;
  }
}

async function poll(path) {
  const bar = $("progress");
  bar.hidden = false;
  for (;;) {
    const job = await getJson(path);
    bar.value = job.progress || 0;
    $("job-status").textContent = `${job.status} ${Math.round(100 * (job.progress || 0))} %`;
    if (job.status === "succeeded" || job.status === "failed") {
      bar.hidden = job.status === "succeeded";
      return job;
    }
    await new Promise((resolve) => setTimeout(resolve, POLL_MS));
  }
}

// --- result --------------------------------------------------------------------------

const nameOf = (seg) => state.names.get(seg.primitive_id) || seg.primitive_name || "?";
const runnerUpOf = (seg) =>
  seg.runner_up_id == null ? seg.runner_up_name || "" : state.names.get(seg.runner_up_id) || seg.runner_up_name;
const fixed = (value, digits) => (value == null ? "" : value.toFixed(digits));

async function showResult() {
  const job = state.job;
  const result = job.result;
  $("result").hidden = false;
  $("result-id").textContent = `${job.id.slice(0, 8)} · ${job.library} v${job.library_version}`;
  const gaps = result.gaps || [];
  $("parts").hidden = gaps.length === 0;
  $("parts").textContent =
    `${(result.parts || []).length} parts segmented one by one; gaps at ` +
    gaps.map((g) => `${g.t_start.toFixed(2)}–${g.t_end.toFixed(2)} s`).join(", ");
  $("segments").tBodies[0].replaceChildren(
    ...result.segments.map((seg, i) =>
      el("tr", { className: seg.uncertain ? "uncertain" : "" }, [
        el("td", { textContent: String(i + 1) }),
        el("td", { textContent: seg.t_start.toFixed(2) }),
        el("td", { textContent: seg.t_end.toFixed(2) }),
        el("td", { className: seg.learned ? "primitive learned" : "primitive", textContent: nameOf(seg) + (seg.learned ? " (new)" : "") }),
        el("td", { textContent: fixed(seg.score, 3) }),
        el("td", { className: "confidence", textContent: fixed(seg.confidence, 2) }),
        el("td", { className: "runner-up", textContent: runnerUpOf(seg) }),
        el("td", { className: "flag", textContent: seg.uncertain ? "uncertain" : "" }),
      ]),
    ),
  );
  showRuns(result.runs || []);
  showLearned(result.learned_primitives || []);
  const url = await imageUrl(`/segmentations/${job.id}/plot.png`);
  if (state.plot) URL.revokeObjectURL(state.plot);
  state.plot = url;
  const img = $("plot");
  img.src = url;
  await img.decode();
  img.dataset.rendered = String(Number(img.dataset.rendered || 0) + 1); // for tests: a new plot
}

function showRuns(runs) {
  $("runs-panel").hidden = runs.length === 0;
  $("runs").replaceChildren(
    ...runs.map((run) =>
      el("li", {
        textContent: `${nameOf(run)}${run.learned ? " (new)" : ""} ×${run.count}, ` +
          `${run.t_start.toFixed(2)}–${run.t_end.toFixed(2)} s` +
          (run.count > 1 ? ` (segments ${run.first + 1}–${run.first + run.count})` : ""),
      }),
    ),
  );
}

function showLearned(ids) {
  $("learned-panel").hidden = ids.length === 0;
  $("learned").replaceChildren(
    ...ids.map((id) => {
      const input = el("input", { value: state.names.get(id) || `#${id}`, className: "rename", id: `rename-${id}` });
      const button = el("button", { type: "submit", textContent: "rename" });
      const form = el("form", { className: "row" }, [el("span", { textContent: `#${id}` }), input, button]);
      form.addEventListener("submit", guarded(() => rename(id, input.value.trim())));
      return el("li", {}, [form]);
    }),
  );
}

async function rename(id, name) {
  await sendJson(`/libraries/${encodeURIComponent(state.job.library)}/primitives/${id}`, "PATCH", { name });
  await loadPrimitives();
  await showResult();
}

async function openSvg() {
  if (state.job) window.open(await imageUrl(`/segmentations/${state.job.id}/plot.svg`), "_blank");
}

// --- wiring --------------------------------------------------------------------------

async function start() {
  const health = await (await fetch("/health")).json();
  $("version").textContent = `v${health.version}`;
  try {
    await loadLibraries();
  } catch (err) {
    if (err.status === 401 && !state.key) return; // the key panel asks for one
    throw err;
  }
  $("key-panel").hidden = true;
  $("app").hidden = false;
  $("forget-key").hidden = !state.key;
  document.body.dataset.ready = "true";
}

function wire() {
  $("key-form").addEventListener("submit", guarded(useKey));
  $("forget-key").addEventListener("click", forgetKey);
  $("error-close").addEventListener("click", clearError);
  $("library").addEventListener("change", guarded(loadPrimitives));
  $("recording-file").addEventListener("change", guarded((e) => e.target.files[0] && chooseFile(e.target.files[0])));
  const drop = $("drop");
  drop.addEventListener("dragover", (e) => {
    e.preventDefault();
    drop.classList.add("over");
  });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", guarded((e) => {
    drop.classList.remove("over");
    const file = e.dataTransfer.files[0];
    return file && chooseFile(file);
  }));
  $("segment-form").addEventListener("submit", guarded(segment));
  $("add-primitive").addEventListener("submit", guarded(addPrimitive));
  $("download-svg").addEventListener("click", guarded(openSvg));
  guarded(start)();
}

document.addEventListener("DOMContentLoaded", wire);
