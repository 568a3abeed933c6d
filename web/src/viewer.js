// The report page's 3D view: the part's top, every vertex a grid point on its exact nominal
// face, coloured by its deviation e (or its status); orbit, pan and zoom; a click shows the
// point's e, status, face and the toolpath line that machined it. The data is the report's
// view.json (service/check/view.py); the page holds <div id="viewer" data-view="...">.
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";

// matplotlib's RdBu (the 2D map's colours): red is a gouge, blue is excess
const RDBU = ["#67001f", "#b2182b", "#d6604d", "#f4a582", "#fddbc7", "#f7f7f7", "#d1e5f0", "#92c5de", "#4393c3", "#2166ac", "#053061"];
const STATUS_COLOURS = {
  in_band: "#3a9d5d",
  excess: "#2b6cb0",
  gouge: "#d62728",
  unreachable: "#9e9e9e",
  uncut: "#f2c744",
  not_checkable: "#8e44ad",
};
const OFF_PART = 255;

function decode(b64, Type) {
  const bin = atob(b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Type(bytes.buffer); // little-endian, as every browser's typed arrays are
}

function rdbu(t) {
  // t in [0, 1] (0: the band's lower end, 0.5: e = 0, 1: its upper end)
  const x = Math.min(1, Math.max(0, t)) * (RDBU.length - 1);
  const k = Math.min(RDBU.length - 2, Math.floor(x));
  const a = new THREE.Color(RDBU[k]);
  return a.lerp(new THREE.Color(RDBU[k + 1]), x - k);
}

// e -> [0, 1] as the map's TwoSlopeNorm: the two halves of the band stretched to each half
function normed(e, band) {
  if (e < 0) return 0.5 - 0.5 * Math.min(1, e / band.lower);
  return 0.5 + 0.5 * Math.min(1, e / band.upper);
}

function load(view) {
  const a = view.arrays;
  return {
    ...view,
    x: decode(a.x, Float32Array),
    y: decode(a.y, Float32Array),
    z: decode(a.z, Float32Array),
    e: decode(a.e, Float32Array),
    status: decode(a.status, Uint8Array),
    face: decode(a.face, Int16Array),
    line: decode(a.line, Int32Array),
  };
}

function geometry(v) {
  const n = v.nx * v.ny;
  const pos = new Float32Array(3 * n);
  for (let k = 0; k < n; k++) {
    pos[3 * k] = v.x[k];
    pos[3 * k + 1] = v.y[k];
    pos[3 * k + 2] = v.z[k];
  }
  const ok = (k) => v.status[k] !== OFF_PART;
  const index = [];
  for (let j = 0; j + 1 < v.ny; j++) {
    for (let i = 0; i + 1 < v.nx; i++) {
      const a = j * v.nx + i, b = a + 1, c = a + v.nx, d = c + 1;
      if (ok(a) && ok(b) && ok(d)) index.push(a, b, d);
      if (ok(a) && ok(d) && ok(c)) index.push(a, d, c);
    }
  }
  // off-part vertices stay at the origin of no triangle (NaN would spoil the bounding sphere)
  for (let k = 0; k < n; k++) if (!ok(k)) pos[3 * k] = pos[3 * k + 1] = pos[3 * k + 2] = 0;
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.BufferAttribute(pos, 3));
  g.setAttribute("color", new THREE.BufferAttribute(new Float32Array(3 * n), 3));
  g.setIndex(n > 65535 ? new THREE.Uint32BufferAttribute(index, 1) : new THREE.Uint16BufferAttribute(index, 1));
  g.computeVertexNormals();
  g.computeBoundingBox();
  return g;
}

function paint(g, v, mode) {
  const col = g.getAttribute("color");
  const byStatus = v.statuses.map((s) => new THREE.Color(STATUS_COLOURS[s] || "#777777"));
  const grey = new THREE.Color("#bdbdbd");
  const plain = new THREE.Color("#d9dde2");
  for (let k = 0; k < v.nx * v.ny; k++) {
    const s = v.status[k];
    let c = grey;
    if (s !== OFF_PART && mode === "plain") c = plain;
    else if (s !== OFF_PART) {
      if (mode === "status" || !Number.isFinite(v.e[k])) c = byStatus[s];
      else c = rdbu(normed(v.e[k], v.band));
    }
    col.setXYZ(k, c.r, c.g, c.b);
  }
  col.needsUpdate = true;
}

function legend(el, v, mode) {
  el.replaceChildren();
  if (mode === "plain") return;
  if (mode === "status") {
    for (const s of v.statuses) {
      const item = document.createElement("span");
      const sw = document.createElement("i");
      sw.style.background = STATUS_COLOURS[s];
      item.append(sw, s.replace("_", " "));
      el.append(item);
    }
    return;
  }
  const bar = document.createElement("span");
  bar.className = "bar";
  bar.style.background = `linear-gradient(to right, ${RDBU.join(", ")})`;
  el.append(`gouge ${v.band.lower} mm `, bar, ` ${v.band.upper} mm excess (saturated at the band)`);
}

// a <dl> of (key, value) rows; each value's data-key is its key's first word (for tests)
function definitionList(rows) {
  const dl = document.createElement("dl");
  for (const [key, val] of rows) {
    const dt = document.createElement("dt");
    dt.textContent = key;
    const dd = document.createElement("dd");
    dd.textContent = val;
    dd.dataset.key = key.split(" ")[0];
    dl.append(dt, dd);
  }
  return dl;
}

function describe(v, k) {
  const s = v.statuses[v.status[k]];
  const e = v.e[k];
  const face = v.face[k] >= 0 ? v.faces[v.face[k]] : "none";
  const rows = [
    ["x, y, z (mm)", `${v.x[k].toFixed(3)}, ${v.y[k].toFixed(3)}, ${v.z[k].toFixed(4)}`],
    ["e (mm)", Number.isFinite(e) ? e.toFixed(5) : "not judged"],
    ["status", s],
    ["face", face],
    ["toolpath line", v.line[k] > 0 ? String(v.line[k]) : "none"],
  ];
  return definitionList(rows);
}

// the measured points of a measurement report (its JSON), as spheres at their nominal points
// coloured by e_m, e_s or m; a click on one shows its three deviations
const POINT_KEYS = {
  e_measured: "e_m, the part as measured",
  e_simulated: "e_s, the simulated surface",
  machine_error: "m = e_m − e_s, the machining process",
};

async function measuredPoints(url, v, size) {
  const r = await fetch(url, { credentials: "same-origin" });
  if (!r.ok) throw new Error(`${r.status} ${r.statusText}`);
  const rep = (await r.json()).report;
  const pts = rep.points;
  const mesh = new THREE.InstancedMesh(
    new THREE.SphereGeometry(size, 12, 8),
    new THREE.MeshLambertMaterial({ color: 0xffffff }),
    pts.length,
  );
  const m = new THREE.Matrix4();
  pts.forEach((p, k) => mesh.setMatrixAt(k, m.makeTranslation(p.x, p.y, p.z)));
  const tol = rep.machine_tolerance;
  const reach = Math.max(tol, ...pts.map((p) => Math.abs(p.machine_error ?? 0)));
  const paintPoints = (key) => {
    const grey = new THREE.Color("#777777");
    pts.forEach((p, k) => {
      const val = p[key];
      let c = grey;
      if (val !== null && val !== undefined)
        c = key === "machine_error" ? rdbu(0.5 + (0.5 * val) / reach) : rdbu(normed(val, rep.band));
      mesh.setColorAt(k, c);
    });
    mesh.instanceColor.needsUpdate = true;
  };
  const legendOf = (el, key) => {
    el.replaceChildren();
    const bar = document.createElement("span");
    bar.className = "bar";
    bar.style.background = `linear-gradient(to right, ${RDBU.join(", ")})`;
    const [lo, hi] = key === "machine_error" ? [-reach, reach] : [rep.band.lower, rep.band.upper];
    el.append(`${POINT_KEYS[key]}: ${lo.toFixed(4)} mm `, bar, ` ${hi.toFixed(4)} mm`);
  };
  const describePoint = (k) => {
    const p = pts[k];
    const f = (x) => (x === null || x === undefined ? "not cut" : x.toFixed(5));
    const rows = [
      ["label", p.label],
      ["x, y, z (mm)", `${p.x.toFixed(3)}, ${p.y.toFixed(3)}, ${p.z.toFixed(4)}`],
      ["e_m (mm)", f(p.e_measured)],
      ["e_s (mm)", f(p.e_simulated)],
      ["m (mm)", f(p.machine_error)],
      ["face", p.off_face ? `${p.face} (landed on ${p.landed_on})` : p.face],
    ];
    return definitionList(rows);
  };
  return { mesh, paintPoints, legendOf, describePoint, count: pts.length };
}

async function start(root) {
  const canvasBox = root.querySelector(".viewer-canvas");
  const info = root.querySelector(".viewer-info");
  const legendEl = root.querySelector(".viewer-legend");
  let v;
  try {
    const r = await fetch(root.dataset.view, { credentials: "same-origin" });
    if (!r.ok) throw new Error(`${r.status} ${r.statusText}`);
    v = load(await r.json());
  } catch (err) {
    root.dataset.state = "failed";
    info.textContent = `The 3D view could not be loaded: ${err.message}`;
    return;
  }
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  if (!renderer.getContext()) throw new Error("no WebGL");
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  const width = () => canvasBox.clientWidth || 800;
  const height = () => canvasBox.clientHeight || 500;
  renderer.setSize(width(), height());
  canvasBox.append(renderer.domElement);

  const scene = new THREE.Scene();
  scene.background = new THREE.Color("#f4f5f7");
  const g = geometry(v);
  let mode = "deviation";
  paint(g, v, mode);
  legend(legendEl, v, mode);
  const mesh = new THREE.Mesh(g, new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide }));
  scene.add(mesh);
  scene.add(new THREE.AmbientLight(0xffffff, 1.4));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(-1, 1, 1.2);
  scene.add(sun);
  const marker = new THREE.Mesh(
    new THREE.SphereGeometry(1, 16, 12),
    new THREE.MeshBasicMaterial({ color: 0x111111 }),
  );
  marker.visible = false;
  scene.add(marker);

  const box = g.boundingBox;
  const centre = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3()).length();
  marker.scale.setScalar(size / 300);
  let points = null;
  let pointKey = "machine_error";
  if (root.dataset.points) {
    points = await measuredPoints(root.dataset.points, v, size / 130);
    scene.add(points.mesh);
    mode = "plain";
    paint(g, v, mode);
    points.paintPoints(pointKey);
    points.legendOf(legendEl, pointKey);
  }
  const camera = new THREE.PerspectiveCamera(35, width() / height(), size / 100, size * 10);
  camera.up.set(0, 0, 1);
  const controls = new OrbitControls(camera, renderer.domElement);
  const views = {
    iso: () => camera.position.set(centre.x - 0.55 * size, centre.y - 0.85 * size, centre.z + 0.9 * size),
    top: () => camera.position.set(centre.x, centre.y - 1e-3 * size, centre.z + 1.6 * size),
  };
  const reset = (name) => {
    views[name]();
    controls.target.copy(centre);
    controls.update();
  };
  reset("iso");
  const draw = () => renderer.render(scene, camera);
  controls.addEventListener("change", draw);

  // a click (not a drag) picks the nearest vertex of the triangle under the pointer
  const ray = new THREE.Raycaster();
  let down = null;
  renderer.domElement.addEventListener("pointerdown", (ev) => (down = [ev.clientX, ev.clientY]));
  renderer.domElement.addEventListener("pointerup", (ev) => {
    if (!down || Math.hypot(ev.clientX - down[0], ev.clientY - down[1]) > 4) return;
    const rect = renderer.domElement.getBoundingClientRect();
    const ndc = new THREE.Vector2(
      ((ev.clientX - rect.left) / rect.width) * 2 - 1,
      -((ev.clientY - rect.top) / rect.height) * 2 + 1,
    );
    ray.setFromCamera(ndc, camera);
    const onPoint = points && ray.intersectObject(points.mesh)[0];
    if (onPoint) {
      marker.visible = false;
      info.replaceChildren(points.describePoint(onPoint.instanceId));
      info.dataset.point = String(onPoint.instanceId);
      draw();
      return;
    }
    const hit = ray.intersectObject(mesh)[0];
    if (!hit) return;
    const p = g.getAttribute("position");
    let best = hit.face.a, bestD = Infinity;
    for (const k of [hit.face.a, hit.face.b, hit.face.c]) {
      const d = hit.point.distanceToSquared(new THREE.Vector3(p.getX(k), p.getY(k), p.getZ(k)));
      if (d < bestD) (best = k), (bestD = d);
    }
    marker.position.set(p.getX(best), p.getY(best), p.getZ(best));
    marker.visible = true;
    info.replaceChildren(describe(v, best));
    info.dataset.vertex = String(best);
    draw();
  });

  for (const b of root.querySelectorAll("button[data-mode]")) {
    b.addEventListener("click", () => {
      mode = b.dataset.mode;
      paint(g, v, mode);
      if (points && mode === "plain") points.legendOf(legendEl, pointKey);
      else legend(legendEl, v, mode);
      draw();
    });
  }
  for (const b of root.querySelectorAll("button[data-points]")) {
    b.addEventListener("click", () => {
      pointKey = b.dataset.points;
      points.paintPoints(pointKey);
      points.legendOf(legendEl, pointKey);
      draw();
    });
  }
  for (const b of root.querySelectorAll("button[data-view]")) {
    b.addEventListener("click", () => {
      reset(b.dataset.view);
      draw();
    });
  }
  new ResizeObserver(() => {
    renderer.setSize(width(), height());
    camera.aspect = width() / height();
    camera.updateProjectionMatrix();
    draw();
  }).observe(canvasBox);
  draw();
  const note = root.querySelector(".viewer-note");
  if (note && v.stride > 1)
    note.textContent = `Each vertex is the worst of ${v.stride} × ${v.stride} grid points (${v.nx} × ${v.ny} shown).`;
  info.textContent = points
    ? `${points.count} measured points. Click one: its e_m, e_s and m show here; click the part for its simulated e.`
    : "Click the part: the point's deviation, status, face and toolpath line show here.";
  root.dataset.state = "ready";
}

for (const root of document.querySelectorAll("#viewer[data-view]")) {
  start(root).catch((err) => {
    root.dataset.state = "failed";
    root.querySelector(".viewer-info").textContent = `The 3D view needs WebGL: ${err.message}`;
  });
}
