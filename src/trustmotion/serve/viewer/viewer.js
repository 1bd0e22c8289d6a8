// The trustmotion viewer: ask the API for a motion, follow its progress, play the skeleton in 3D; or drop a
// .bvh file to play it with the same player. No build step: three.js is vendored and loaded as ES modules.
import * as THREE from "three";
import { OrbitControls } from "/viewer/vendor/OrbitControls.js";

const $ = (id) => document.getElementById(id);
const SPACING = 1.3; // metres between samples shown side by side

// ------------------------------------------------------------------------------------------ API
function headers(extra = {}) {
  const key = $("apikey").value.trim();
  return key ? { ...extra, "X-API-Key": key } : extra;
}

async function api(path, options = {}) {
  const r = await fetch(path, { ...options, headers: headers(options.headers || {}) });
  let body = null;
  try { body = await r.json(); } catch { body = { error: `HTTP ${r.status}` }; }
  return { status: r.status, ok: r.ok, body };
}

function setStatus(text, isError = false) {
  $("status").textContent = text;
  $("status").classList.toggle("error", isError);
}

async function loadModels() {
  const r = await api("/v1/models");
  if (!r.ok) { setStatus(r.body.error || "cannot list the models", true); return; }
  const select = $("model");
  select.innerHTML = "";
  for (const m of r.body.models) {
    const o = document.createElement("option");
    o.value = m.name; o.textContent = `${m.name} (up to ${m.max_seconds} s)`;
    select.appendChild(o);
  }
  $("models").textContent = r.body.models.map((m) => `${m.name}: ${m.precision} on ${m.device}`).join(" · ");
}

function showVerdict(safety, refusedMessage) {
  const box = $("verdict");
  box.hidden = false;
  box.className = "";
  const v = safety && safety[0];
  if (refusedMessage) {
    box.classList.add("refused");
    // the API's hint names the request field; on this page the field is the checkbox
    const hint = "; tick “generate a safe rewrite” to generate its rewrite instead";
    box.textContent = `Refused: ${refusedMessage.replace(/; ask with rewrite_unsafe=true.*$/, hint)}`;
  } else if (v && (v.action === "rewrite" || v.action === "span-rewrite")) {
    box.classList.add("rewritten");
    box.textContent = `Safety: level ${v.level}, generated from the rewrite “${v.generated_from}”`;
  } else if (v) {
    box.textContent = v.level === null ? "Safety gate off" : `Safety: level ${v.level} (${v.reason})`;
  }
  box.dataset.action = refusedMessage ? "refused" : (v ? v.action : "");
}

async function generate(event) {
  event.preventDefault();
  const prompt = $("prompt").value.trim() || $("prompt").placeholder;
  const body = {
    prompt, seconds: Number($("seconds").value), seed: Number($("seed").value),
    num_samples: Number($("samples").value), model: $("model").value || null,
    rewrite_unsafe: $("rewrite").checked,
  };
  $("generate").disabled = true;
  $("verdict").hidden = true;
  $("downloads").hidden = true;
  try {
    const r = await api("/v1/motions", {
      method: "POST", body: JSON.stringify(body), headers: { "Content-Type": "application/json" },
    });
    if (r.status === 422 && r.body.refused) { showVerdict(r.body.safety, r.body.error); setStatus(""); return; }
    if (!r.ok) { setStatus(r.body.error || `HTTP ${r.status}`, true); return; }
    showVerdict(r.body.safety, null);
    const job = await follow(r.body.id);
    if (job) show(job);
  } finally {
    $("generate").disabled = false;
  }
}

async function follow(id) {
  const bar = $("progress");
  bar.hidden = false; bar.value = 0;
  for (;;) {
    const r = await api(`/v1/motions/${id}?joints=false`);
    if (!r.ok) { setStatus(r.body.error, true); bar.hidden = true; return null; }
    const j = r.body;
    if (j.progress.total) { bar.max = j.progress.total; bar.value = j.progress.step; }
    setStatus(j.status === "queued" ? "waiting in the queue…" : `denoising step ${j.progress.step} of ${j.progress.total}`);
    if (j.status === "failed") { setStatus(j.error, true); bar.hidden = true; return null; }
    if (j.status === "done") {
      bar.hidden = true;
      const full = await api(`/v1/motions/${id}`);
      setStatus(`${j.num_samples} motion(s) of ${j.seconds} s, generated in ${j.timings.generate_s} s`);
      return full.body;
    }
    await new Promise((res) => setTimeout(res, 250));
  }
}

function show(job) {
  const motions = job.joints.map((frames, k) => ({ frames, parents: job.skeleton.parents, fps: job.fps, title: job.texts[k] }));
  player.load(motions);
  const links = $("downloads");
  links.innerHTML = "";
  const add = (label, path, name) => {
    const a = document.createElement("a");
    a.href = "#"; a.textContent = label; a.dataset.path = path; a.dataset.name = name;
    a.addEventListener("click", (e) => { e.preventDefault(); download(path, name); });
    links.appendChild(a);
  };
  for (let k = 0; k < job.num_samples; k++) {
    add(`BVH ${k + 1}`, `${job.links.bvh}?sample=${k}`, `motion_${k}.bvh`);
    add(`MP4 ${k + 1}`, `${job.links.mp4}?sample=${k}`, `motion_${k}.mp4`);
  }
  add("results.npy", job.links.results, "results.npy");
  links.hidden = false;
}

async function download(path, name) {
  const r = await fetch(path, { headers: headers() });
  if (!r.ok) { setStatus(`download failed: HTTP ${r.status}`, true); return; }
  const url = URL.createObjectURL(await r.blob());
  const a = document.createElement("a");
  a.href = url; a.download = name; document.body.appendChild(a); a.click(); a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

// ------------------------------------------------------------------------------------------ BVH
function axisMatrix(axis, deg) {
  const m = new THREE.Matrix4();
  const r = THREE.MathUtils.degToRad(deg);
  if (axis === "X") m.makeRotationX(r); else if (axis === "Y") m.makeRotationY(r); else m.makeRotationZ(r);
  return m;
}

export function parseBVH(text) {
  const tokens = text.split(/\s+/).filter(Boolean);
  let i = 0;
  const next = () => { if (i >= tokens.length) throw new Error("the file ends early"); return tokens[i++]; };
  const names = [], parents = [], offsets = [], channels = [];
  const stack = [];
  if (next().toUpperCase() !== "HIERARCHY") throw new Error("not a BVH file (no HIERARCHY)");
  for (;;) {
    const t = next();
    const word = t.toUpperCase();
    if (word === "ROOT" || word === "JOINT" || word === "END") {
      const name = word === "END" ? (next(), null) : next();
      if (next() !== "{") throw new Error(`expected { after ${t}`);
      if (next().toUpperCase() !== "OFFSET") throw new Error(`expected OFFSET in ${name || "End Site"}`);
      const off = [Number(next()), Number(next()), Number(next())];
      if (off.some(Number.isNaN)) throw new Error("an OFFSET is not three numbers");
      if (name === null) { stack.push(-1); continue; } // End Site: no joint of its own
      const j = names.length;
      names.push(name); parents.push(stack.length ? stack[stack.length - 1] : -1); offsets.push(off);
      if (next().toUpperCase() !== "CHANNELS") throw new Error(`expected CHANNELS in ${name}`);
      const n = Number(next());
      channels.push(Array.from({ length: n }, () => next()));
      stack.push(j);
    } else if (t === "}") {
      stack.pop();
      if (!stack.length) break;
    } else {
      throw new Error(`unexpected ${t} in the hierarchy`);
    }
  }
  // stack entries of End Sites are -1: the parent of a joint is the nearest real joint above it
  if (next().toUpperCase() !== "MOTION") throw new Error("no MOTION section");
  next(); const nFrames = Number(next());
  next(); next(); const frameTime = Number(next());
  if (!(nFrames > 0) || !(frameTime > 0)) throw new Error("bad Frames or Frame Time");
  const width = channels.reduce((s, c) => s + c.length, 0);
  const frames = [];
  for (let f = 0; f < nFrames; f++) {
    const row = Array.from({ length: width }, () => Number(next()));
    if (row.some(Number.isNaN)) throw new Error(`frame ${f + 1} holds something that is not a number`);
    frames.push(row);
  }
  return { names, parents, offsets, channels, frames, fps: 1 / frameTime };
}

export function bvhPositions(bvh) {
  const J = bvh.names.length;
  const out = [];
  const world = Array.from({ length: J }, () => new THREE.Matrix4());
  for (const row of bvh.frames) {
    let c = 0;
    const frame = [];
    for (let j = 0; j < J; j++) {
      const local = new THREE.Matrix4();
      const t = new THREE.Vector3(...bvh.offsets[j]);
      const rot = new THREE.Matrix4();
      for (const ch of bvh.channels[j]) {
        const v = row[c++];
        const axis = ch[0].toUpperCase();
        if (ch.toLowerCase().endsWith("position")) t.setComponent("XYZ".indexOf(axis), v);
        else rot.multiply(axisMatrix(axis, v));
      }
      local.makeTranslation(t.x, t.y, t.z).multiply(rot);
      world[j] = bvh.parents[j] < 0 ? local : world[bvh.parents[j]].clone().multiply(local);
      const p = new THREE.Vector3().setFromMatrixPosition(world[j]);
      frame.push([p.x, p.y, p.z]);
    }
    out.push(frame);
  }
  const ys = out[0].map((p) => p[1]);
  const height = Math.max(...ys) - Math.min(...ys);
  const scale = height > 10 ? 0.01 : 1; // centimetres (game engines) to metres
  return scale === 1 ? out : out.map((f) => f.map((p) => p.map((x) => x * scale)));
}

// ------------------------------------------------------------------------------------------ player
class Player {
  constructor(stage) {
    this.stage = stage;
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(0xffffff);
    stage.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
    this.camera.position.set(1.6, 1.6, 3.2);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.set(0, 0.9, 0);
    this.scene.add(new THREE.GridHelper(20, 40, 0x999999, 0xdddddd));
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x444444, 2));
    this.motions = [];
    this.groups = [];
    this.playing = true;
    this.time = 0;
    this.frame = 0;
    this.renderedFrames = 0;
    this.clock = new THREE.Clock();
    new ResizeObserver(() => this.resize()).observe(stage);
    this.resize();
    this.renderer.setAnimationLoop(() => this.tick());
  }

  resize() {
    const w = this.stage.clientWidth, h = this.stage.clientHeight;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / Math.max(h, 1);
    this.camera.updateProjectionMatrix();
  }

  load(motions) {
    for (const g of this.groups) this.scene.remove(g);
    this.motions = motions;
    this.groups = motions.map((m, k) => {
      const group = new THREE.Group();
      group.position.x = (k - (motions.length - 1) / 2) * SPACING;
      const pairs = m.parents.map((p, j) => (p >= 0 ? [p, j] : null)).filter(Boolean);
      const bones = new THREE.BufferGeometry();
      bones.setAttribute("position", new THREE.BufferAttribute(new Float32Array(pairs.length * 6), 3));
      const colour = new THREE.Color().setHSL((0.58 + 0.17 * k) % 1, 0.6, 0.45);
      group.add(new THREE.LineSegments(bones, new THREE.LineBasicMaterial({ color: colour })));
      const joints = new THREE.InstancedMesh(new THREE.SphereGeometry(0.025, 10, 8),
        new THREE.MeshStandardMaterial({ color: colour }), m.parents.length);
      group.add(joints);
      group.userData = { pairs, bones, joints };
      this.scene.add(group);
      return group;
    });
    this.length = Math.max(...motions.map((m) => m.frames.length));
    this.fps = motions[0].fps || 20;
    this.time = 0;
    $("scrub").max = String(this.length - 1);
    $("controls").hidden = false;
    $("drop-hint").hidden = true;
    this.pose(0);
  }

  pose(f) {
    this.frame = f;
    const m4 = new THREE.Matrix4();
    this.motions.forEach((m, k) => {
      const frame = m.frames[Math.min(f, m.frames.length - 1)];
      const { pairs, bones, joints } = this.groups[k].userData;
      const arr = bones.attributes.position.array;
      pairs.forEach(([a, b], i) => { arr.set(frame[a], i * 6); arr.set(frame[b], i * 6 + 3); });
      bones.attributes.position.needsUpdate = true;
      bones.computeBoundingSphere();
      frame.forEach((p, j) => joints.setMatrixAt(j, m4.makeTranslation(p[0], p[1], p[2])));
      joints.instanceMatrix.needsUpdate = true;
      joints.computeBoundingSphere();
    });
    $("scrub").value = String(f);
    $("frame").textContent = `${f + 1} / ${this.length}`;
  }

  tick() {
    const dt = this.clock.getDelta();
    if (this.motions.length && this.playing) {
      this.time += dt;
      const f = Math.floor(this.time * this.fps) % this.length;
      if (f !== this.frame) this.pose(f);
    }
    this.controls.update();
    this.renderer.render(this.scene, this.camera);
    this.renderedFrames += 1;
    window.viewerState = { frame: this.frame, length: this.length || 0, playing: this.playing,
                           samples: this.motions.length, renderedFrames: this.renderedFrames };
  }

  toggle() {
    this.playing = !this.playing;
    $("play").textContent = this.playing ? "Pause" : "Play";
  }

  seek(f) {
    this.time = f / this.fps;
    this.pose(f);
  }
}

const player = new Player($("stage"));
$("ask").addEventListener("submit", generate);
$("play").addEventListener("click", () => player.toggle());
$("scrub").addEventListener("input", (e) => player.seek(Number(e.target.value)));
const stage = $("stage");
stage.addEventListener("dragover", (e) => { e.preventDefault(); stage.classList.add("dragging"); });
stage.addEventListener("dragleave", () => stage.classList.remove("dragging"));
stage.addEventListener("drop", async (e) => {
  e.preventDefault();
  stage.classList.remove("dragging");
  const file = e.dataTransfer.files[0];
  if (!file) return;
  try {
    const bvh = parseBVH(await file.text());
    player.load([{ frames: bvhPositions(bvh), parents: bvh.parents, fps: bvh.fps, title: file.name }]);
    setStatus(`${file.name}: ${bvh.names.length} joints, ${bvh.frames.length} frames at ${bvh.fps.toFixed(1)} fps`);
    $("downloads").hidden = true;
  } catch (err) {
    setStatus(`${file.name}: ${err.message}`, true);
  }
});
loadModels();
