// circmesh view: polls the stream's manifest, adds each final tile as it appears, draws the
// boundary and non-manifold edges of what is final so far. Display only: tiles arrive
// decimated to a face budget (?faces=N, total), the mesh files are never changed.
'use strict';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
let faceBudget = Number(params.get('faces') || 4000000);
// a frame slower than this makes the page draw fewer faces (unless ?faces=N fixes the budget)
const TARGET_MS = Number(params.get('target_ms') || 100);
const MIN_BUDGET = 2000;
const POLL_MS = Number(params.get('poll') || 1000);
const BENCH_FRAMES = Number(params.get('bench') || 30);
let segmentBudget = Number(params.get('segments') || 400000);

const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio);
renderer.setSize(window.innerWidth, window.innerHeight);
document.body.appendChild(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0x20242a);
const camera = new THREE.PerspectiveCamera(45, window.innerWidth / window.innerHeight, 1e-3, 1e7);
scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 0.65));
const sun = new THREE.DirectionalLight(0xffffff, 0.55);
sun.position.set(0.3, 0.5, 1);
camera.add(sun);
scene.add(camera);
const controls = new THREE.OrbitControls(camera, renderer.domElement);
controls.addEventListener('change', render);

const tiles = new Map(); // id -> { group, entry, drawn, doneSeen }
let edgeLines = { boundary: null, nonmanifold: null, perTile: new Map() };
let finalSeen = -1;
let fitted = false;
let benchDone = false;
let doneSeen = false;

function render() { renderer.render(scene, camera); }
window.addEventListener('resize', () => {
  camera.aspect = window.innerWidth / window.innerHeight;
  camera.updateProjectionMatrix();
  renderer.setSize(window.innerWidth, window.innerHeight);
  render();
});

function tileColour(id) {
  const c = new THREE.Color();
  c.setHSL(((id * 0.618033988749895) % 1 + 1) % 1, 0.55, 0.58);
  return c;
}

// the stages a face can come from, in the server's order (display::SOURCES)
const SOURCES = [
  { name: 'confident', colour: 0x4f9d69 },
  { name: 'second chance', colour: 0xe0b040 },
  { name: 'geometric', colour: 0x4a90d9 },
  { name: 'hole filling', colour: 0xd9534f },
  { name: 'not recorded', colour: 0x9a9a9a },
];

function materials(id) {
  const mode = $('colour').value;
  if (mode === 'source') {
    // one material per source; the geometry's groups pick them
    return [SOURCES.map((s) => new THREE.MeshPhongMaterial({ color: s.colour, flatShading: true, side: THREE.DoubleSide }))];
  }
  if (mode === 'normal') return [new THREE.MeshNormalMaterial({ flatShading: true, side: THREE.DoubleSide })];
  if (mode === 'winding') {
    return [new THREE.MeshPhongMaterial({ color: 0x4a90d9, flatShading: true, side: THREE.FrontSide }),
            new THREE.MeshPhongMaterial({ color: 0xd94a4a, flatShading: true, side: THREE.BackSide })];
  }
  return [new THREE.MeshPhongMaterial({ color: tileColour(id), flatShading: true, side: THREE.DoubleSide })];
}

function tileGroup(id, geometry) {
  const g = new THREE.Group();
  for (const m of materials(id)) {
    const mesh = new THREE.Mesh(geometry, m);
    mesh.userData.tile = id;
    g.add(mesh);
  }
  return g;
}

function parseTile(buf) {
  const head = new DataView(buf, 0, 12 + 8 * SOURCES.length);
  const magic = String.fromCharCode(...new Uint8Array(buf, 0, 4));
  if (magic !== 'CMV2') throw new Error('not a tile buffer');
  const nv = head.getUint32(4, true), nf = head.getUint32(8, true);
  const count = (k) => head.getUint32(12 + 4 * k, true);
  const drawnBySource = SOURCES.map((_, s) => count(s));
  const fullBySource = SOURCES.map((_, s) => count(SOURCES.length + s));
  const at = 12 + 8 * SOURCES.length;
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(buf, at, nv * 3), 3));
  geometry.setIndex(new THREE.BufferAttribute(new Uint32Array(buf, at + nv * 12, nf * 3), 1));
  // faces arrive ordered by source: one draw group per source (used when colouring by source)
  let first = 0;
  drawnBySource.forEach((n, s) => { if (n) geometry.addGroup(first * 3, n * 3, s); first += n; });
  geometry.computeBoundingSphere();
  const full = fullBySource.reduce((a, b) => a + b, 0);
  return { geometry, faces: nf, full, fullBySource };
}

// the legend of the source colours, with the faces of each source in the tiles shown
function sourceLegend() {
  const on = $('colour').value === 'source';
  $('legend').hidden = !on;
  if (!on) return;
  const totals = SOURCES.map(() => 0);
  for (const t of tiles.values()) t.fullBySource.forEach((n, s) => { totals[s] += n; });
  $('legend').innerHTML = SOURCES.map((s, i) => (totals[i] || i < 4
    ? `<div><span class="swatch" style="background:#${s.colour.toString(16).padStart(6, '0')}"></span>` +
      `${s.name} <span id="source-${i}">${totals[i].toLocaleString('en')}</span></div>` : '')).join('');
}

async function loadTile(entry, totalPoints) {
  const share = totalPoints > 0 ? entry.points / totalPoints : 1;
  const budget = Math.max(64, Math.floor(faceBudget * share));
  const r = await fetch(`api/tile/${entry.id}?faces=${budget}`, { cache: 'no-store' });
  if (!r.ok) throw new Error(`tile ${entry.id}: ${(await r.text()).trim()}`);
  const t = parseTile(await r.arrayBuffer());
  const old = tiles.get(entry.id);
  if (old) { scene.remove(old.group); old.group.children[0].geometry.dispose(); }
  const group = tileGroup(entry.id, t.geometry);
  scene.add(group);
  tiles.set(entry.id, { group, entry, drawn: t.faces, full: t.full, fullBySource: t.fullBySource });
}

function segments(buf) {
  const dv = new DataView(buf);
  if (String.fromCharCode(...new Uint8Array(buf, 0, 4)) !== 'CME1') throw new Error('not an edge buffer');
  // totals, then how many segments of each kind were sent (the server thins big sets)
  const nb = dv.getUint32(4, true), nn = dv.getUint32(8, true);
  const sb = dv.getUint32(12, true), sn = dv.getUint32(16, true);
  const make = (first, n, total) => {
    const pos = new Float32Array(n * 6);
    const owner = new Uint32Array(n);
    for (let i = 0; i < n; i++) {
      const o = 20 + (first + i) * 28;
      for (let k = 0; k < 6; k++) pos[i * 6 + k] = dv.getFloat32(o + 4 * k, true);
      owner[i] = dv.getUint32(o + 24, true);
    }
    return { pos, owner, n: total, sent: n };
  };
  return { boundary: make(0, sb, nb), nonmanifold: make(sb, sn, nn) };
}

function lines(s, colour) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(s.pos, 3));
  const l = new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: colour, depthTest: true }));
  l.renderOrder = 1;
  return l;
}

async function loadEdges() {
  const r = await fetch(`api/edges?max=${segmentBudget}`, { cache: 'no-store' });
  if (!r.ok) return;
  const s = segments(await r.arrayBuffer());
  for (const k of ['boundary', 'nonmanifold']) {
    if (edgeLines[k]) { scene.remove(edgeLines[k]); edgeLines[k].geometry.dispose(); }
  }
  edgeLines.boundary = lines(s.boundary, 0xff3030);
  edgeLines.nonmanifold = lines(s.nonmanifold, 0xffff00);
  edgeLines.boundary.visible = $('show-boundary').checked;
  edgeLines.nonmanifold.visible = $('show-nonmanifold').checked;
  scene.add(edgeLines.boundary, edgeLines.nonmanifold);
  edgeLines.perTile = new Map();
  for (const id of s.boundary.owner) edgeLines.perTile.set(id, (edgeLines.perTile.get(id) || 0) + 1);
  const thin = (k) => (s[k].sent < s[k].n ? ` (${s[k].sent.toLocaleString('en')} drawn)` : '');
  $('boundary').textContent = s.boundary.n.toLocaleString('en') + thin('boundary');
  $('nonmanifold').textContent = s.nonmanifold.n.toLocaleString('en') + thin('nonmanifold');
}

function fit(m) {
  const o = m.grid.origin;
  const box = new THREE.Box3();
  for (const t of m.tiles) {
    box.expandByPoint(new THREE.Vector3(t.min[0] - o[0], t.min[1] - o[1], t.min[2] - o[2]));
    box.expandByPoint(new THREE.Vector3(t.max[0] - o[0], t.max[1] - o[1], t.max[2] - o[2]));
  }
  const c = box.getCenter(new THREE.Vector3());
  const r = box.getSize(new THREE.Vector3()).length() / 2 || 1;
  controls.target.copy(c);
  camera.position.copy(c).add(new THREE.Vector3(0.6, -1.2, 0.9).normalize().multiplyScalar(r * 2.6));
  camera.up.set(0, 0, 1);
  camera.near = r / 1000; camera.far = r * 100;
  camera.updateProjectionMatrix();
  controls.update();
}

function seconds(s) {
  if (!isFinite(s)) return '–';
  return s >= 90 ? `${Math.floor(s / 60)} min ${Math.round(s % 60)} s` : `${s.toFixed(1)} s`;
}

function panel(m) {
  const finals = m.tiles.filter((t) => t.state === 'final');
  const total = m.tiles.reduce((s, t) => s + t.points, 0);
  const done = finals.reduce((s, t) => s + t.points, 0);
  $('tiles-shown').textContent = tiles.size;
  $('tiles-final').textContent = m.final_tiles;
  $('tiles-total').textContent = m.total_tiles;
  $('points').textContent = `${done.toLocaleString('en')} of ${total.toLocaleString('en')} in final tiles`;
  $('faces').textContent = Number(m.total_faces).toLocaleString('en');
  let drawn = 0;
  for (const t of tiles.values()) drawn += t.drawn;
  $('faces-drawn').textContent = drawn.toLocaleString('en');
  if (m.elapsed_s !== undefined) {
    $('elapsed').textContent = seconds(m.elapsed_s);
    $('eta').textContent = m.done ? 'done' : done > 0 ? seconds(m.elapsed_s * (total - done) / done) : '–';
  }
  sourceLegend();
  $('status').textContent = m.done ? 'finished' : 'running';
  document.body.dataset.state = m.done ? 'done' : 'running';
}

async function serverClock() {
  const r = await fetch('api/clock', { cache: 'no-store' });
  return Number(await r.text()) / 1000;
}

async function measureFrames() {
  // each frame drawn and read back (readPixels waits for the GPU), the camera turning; timed
  // against the server's clock, since a headless browser on virtual time has a frozen page clock
  const gl = renderer.getContext();
  const px = new Uint8Array(4);
  // at most BENCH_FRAMES frames, and no more once two seconds have gone by (slow renderers)
  const t0 = await serverClock();
  let frames = 0, t1 = t0;
  while (frames < BENCH_FRAMES && (frames < 2 || t1 - t0 < 2000)) {
    camera.position.sub(controls.target).applyAxisAngle(camera.up, 0.05).add(controls.target);
    camera.lookAt(controls.target);
    render();
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    frames++;
    if (frames >= 2) t1 = await serverClock();
  }
  return (t1 - t0) / frames;
}

// Level of detail: while a frame takes longer than TARGET_MS, reload the tiles with a face
// budget scaled down to fit (display only), at most four times; edge lines shrink with the faces.
async function settleDetail(m) {
  const totalPoints = m.tiles.reduce((s, t) => s + t.points, 0);
  let ms = await measureFrames();
  for (let i = 0; i < 4 && ms > TARGET_MS && !params.has('faces') && faceBudget > MIN_BUDGET; i++) {
    // faces and edge lines both cost: both budgets shrink by the same factor
    const f = Math.min(0.5, TARGET_MS / ms);
    faceBudget = Math.max(MIN_BUDGET, Math.floor(faceBudget * f));
    if (!params.has('segments')) segmentBudget = Math.max(MIN_BUDGET, Math.floor(segmentBudget * f));
    for (const t of tiles.values()) await loadTile(t.entry, totalPoints);
    await loadEdges();
    panel(m);
    ms = await measureFrames();
  }
  $('frame-ms').textContent = ms.toFixed(1);
  document.body.dataset.frames = 'measured';
}

async function poll() {
  try {
    const r = await fetch('api/manifest', { cache: 'no-store' });
    if (!r.ok) { $('status').textContent = `waiting: ${(await r.text()).trim()}`; return schedule(); }
    const m = await r.json();
    if (!fitted && m.tiles.length) { fit(m); fitted = true; }
    const totalPoints = m.tiles.reduce((s, t) => s + t.points, 0);
    const rewrite = m.done && !doneSeen; // final windings were applied to every tile
    let changed = rewrite;
    for (const t of m.tiles) {
      if (t.state !== 'final' || !t.file) continue;
      if (!tiles.has(t.id) || rewrite) { await loadTile(t, totalPoints); changed = true; }
    }
    doneSeen = m.done;
    if (m.final_tiles !== finalSeen || rewrite) { await loadEdges(); finalSeen = m.final_tiles; }
    panel(m);
    if (changed) render(); // drawing a big scene in a software renderer takes seconds
    if (m.done && tiles.size === m.final_tiles) {
      if (!benchDone) { benchDone = true; await settleDetail(m); panel(m); render(); }
      return; // nothing will change any more
    }
  } catch (e) {
    $('status').textContent = `error: ${e.message}`;
  }
  schedule();
}
function schedule() { setTimeout(poll, POLL_MS); }

function restyle() {
  for (const [id, t] of tiles) {
    const geometry = t.group.children[0].geometry;
    scene.remove(t.group);
    t.group = tileGroup(id, geometry);
    scene.add(t.group);
  }
  sourceLegend();
  render();
}
$('colour').addEventListener('change', restyle);
$('show-boundary').addEventListener('change', (e) => { if (edgeLines.boundary) edgeLines.boundary.visible = e.target.checked; render(); });
$('show-nonmanifold').addEventListener('change', (e) => { if (edgeLines.nonmanifold) edgeLines.nonmanifold.visible = e.target.checked; render(); });
$('screenshot').addEventListener('click', () => {
  render();
  const a = $('download');
  a.href = renderer.domElement.toDataURL('image/png');
  a.textContent = 'save picture';
  a.click();
});
renderer.domElement.addEventListener('click', (ev) => {
  const ray = new THREE.Raycaster();
  ray.setFromCamera(new THREE.Vector2((ev.clientX / window.innerWidth) * 2 - 1, -(ev.clientY / window.innerHeight) * 2 + 1), camera);
  const meshes = [];
  for (const t of tiles.values()) meshes.push(t.group.children[0]);
  const hit = ray.intersectObjects(meshes)[0];
  if (!hit) return;
  const t = tiles.get(hit.object.userData.tile);
  const e = t.entry;
  const bySource = SOURCES.map((s, i) => (t.fullBySource[i] ? `${s.name} ${t.fullBySource[i]}` : ''))
    .filter((x) => x).join(', ');
  $('tile-info').textContent = `tile ${e.id} (${e.file})\npoints ${e.points}, vertices ${e.vertices}\n` +
    `faces ${e.faces} (${t.drawn} drawn), halo ${e.halo_cells} cells\n` +
    `faces by source: ${bySource}\n` +
    `boundary edges drawn ${edgeLines.perTile.get(e.id) || 0}`;
});

// the controls' starting values can come from the URL (?colour=normal&boundary=0&nonmanifold=0)
if (params.has('colour')) $('colour').value = params.get('colour');
for (const k of ['boundary', 'nonmanifold']) if (params.get(k) === '0') $(`show-${k}`).checked = false;
poll();
