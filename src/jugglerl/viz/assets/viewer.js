// jugglerl 3-D replay viewer. Inlined into one HTML page after three.bundle.min.js (global THREE)
// and the JSON block with id "jugglerl-data" written by jugglerl/viz/html_viewer.py.
// World frame: z up, metres. Quaternions in the data are (w, x, y, z), body to world.
// Test hook: window.jugglerlViewer (frames, setFrame, ballPosition, selectEpisode, ...).
(function () {
  "use strict";
  const data = JSON.parse(document.getElementById("jugglerl-data").textContent);
  const $ = (id) => document.getElementById(id);
  const status = $("status");
  const view = $("view");

  function fail(msg) {
    status.textContent = msg;
    status.classList.add("error");
    console.error("jugglerl viewer: " + msg);
  }

  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  } catch (e) {
    fail("WebGL is not available in this browser (" + e.message + ")");
    return;
  }
  const BG = new THREE.Color(0xf4f6f8);
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setClearColor(BG, 1);
  view.appendChild(renderer.domElement);

  const scene = new THREE.Scene();
  const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 100);
  camera.up.set(0, 0, 1);
  camera.position.set(1.25, -1.55, 1.75);
  const controls = new THREE.OrbitControls(camera, renderer.domElement);
  controls.target.set(0, 0, 1.25);
  controls.enableDamping = true;
  controls.update();

  scene.add(new THREE.AmbientLight(0xffffff, 0.9));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(2, -3, 6);
  scene.add(sun);

  const grid = new THREE.GridHelper(4, 20, 0x9aa4ad, 0xd2d8dd);
  grid.rotation.x = Math.PI / 2;
  scene.add(grid);
  const axes = new THREE.Group();
  for (const [dir, color] of [[[0.3, 0, 0], 0xd62728], [[0, 0.3, 0], 0x2ca02c], [[0, 0, 0.3], 0x1f77b4]]) {
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(new Float32Array([0, 0, 0.001, ...dir]), 3));
    axes.add(new THREE.Line(g, new THREE.LineBasicMaterial({ color })));
  }
  scene.add(axes);

  const geo = data.geometry;

  // ----- windows: translucent horizontal bands -------------------------------------------------
  const bands = new THREE.Group();
  scene.add(bands);
  function band(lo, hi, color) {
    const box = new THREE.Mesh(
      new THREE.BoxGeometry(0.9, 0.9, Math.max(hi - lo, 1e-3)),
      new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.13, depthWrite: false, side: THREE.DoubleSide })
    );
    box.position.set(0, 0, (lo + hi) / 2);
    return box;
  }

  // ----- the drone: body, X arms, rotors, racket (+ sweet-spot ring), contact marks ---------------
  const drone = new THREE.Group();
  scene.add(drone);
  const bodyMat = new THREE.MeshStandardMaterial({ color: 0x1f4e9c, roughness: 0.6 });
  drone.add(new THREE.Mesh(new THREE.BoxGeometry(0.07, 0.07, 0.035), bodyMat));
  for (const a of [Math.PI / 4, -Math.PI / 4]) {
    const arm = new THREE.Mesh(new THREE.BoxGeometry(2 * geo.arm_length, 0.012, 0.01), bodyMat);
    arm.rotation.z = a;
    drone.add(arm);
  }
  const rotorMat = new THREE.MeshStandardMaterial({ color: 0x555555, transparent: true, opacity: 0.55, side: THREE.DoubleSide });
  for (let j = 0; j < 4; j++) {
    const ang = Math.PI / 4 + (j * Math.PI) / 2;
    const disc = new THREE.Mesh(new THREE.CircleGeometry(geo.rotor_radius, 24), rotorMat);
    disc.position.set(geo.arm_length * Math.cos(ang), geo.arm_length * Math.sin(ang), 0.012);
    drone.add(disc);
  }
  const racket = new THREE.Mesh(
    new THREE.CylinderGeometry(geo.racket_radius, geo.racket_radius, 0.004, 48),
    new THREE.MeshStandardMaterial({ color: 0x2e2e2e, roughness: 0.8 })
  );
  racket.rotation.x = Math.PI / 2;
  racket.position.z = geo.racket_offset;
  drone.add(racket);
  if (geo.sweet_radius < geo.racket_radius - 1e-6) {
    const ring = new THREE.Mesh(new THREE.RingGeometry(geo.sweet_radius - 0.002, geo.sweet_radius, 48),
      new THREE.MeshBasicMaterial({ color: 0xffd23f, side: THREE.DoubleSide }));
    ring.position.z = geo.racket_offset + 0.0025;
    drone.add(ring);
  }
  const marks = new THREE.Group();
  drone.add(marks);
  const markGeo = new THREE.SphereGeometry(0.0045, 8, 6);
  const markMat = {
    success: new THREE.MeshBasicMaterial({ color: 0x2ca02c }),
    missed: new THREE.MeshBasicMaterial({ color: 0xd62728 }),
    other: new THREE.MeshBasicMaterial({ color: 0x9a9a9a }),
  };

  // ----- the ball and its fading trail -----------------------------------------------------------
  const ball = new THREE.Mesh(new THREE.SphereGeometry(geo.ball_radius, 20, 14),
    new THREE.MeshStandardMaterial({ color: 0xe8731a, roughness: 0.4 }));
  scene.add(ball);
  const TRAIL = Math.max(2, Math.round(1.0 / data.episodes[0].dt));
  const trailPos = new Float32Array(TRAIL * 3);
  const trailCol = new Float32Array(TRAIL * 3);
  const trailGeo = new THREE.BufferGeometry();
  trailGeo.setAttribute("position", new THREE.BufferAttribute(trailPos, 3));
  trailGeo.setAttribute("color", new THREE.BufferAttribute(trailCol, 3));
  scene.add(new THREE.Line(trailGeo, new THREE.LineBasicMaterial({ vertexColors: true })));
  const trailHead = new THREE.Color(0xe8731a);

  // ----- state -----------------------------------------------------------------------------------
  let ep = null;
  let frame = 0;
  let clock = 0;
  let playing = true;
  let last = null;
  const slider = $("timeline");
  const speedSel = $("speed");
  const playBtn = $("play");
  const epSel = $("episode");

  function vec(arr, k, n) { return arr.slice(n * k, n * k + n); }

  function selectEpisode(i) {
    ep = data.episodes[i];
    while (bands.children.length) bands.remove(bands.children[0]);
    bands.add(band(ep.contact_window[0], ep.contact_window[1], 0x2ca02c));
    bands.add(band(ep.apex_window[0], ep.apex_window[1], 0x9467bd));
    slider.max = String(ep.n - 1);
    epSel.value = String(i);
    clock = 0;
    setFrame(0);
  }

  function countUpTo(idx, k) { // indices are sorted: how many are <= k
    let lo = 0, hi = idx.length;
    while (lo < hi) { const m = (lo + hi) >> 1; if (idx[m] <= k) lo = m + 1; else hi = m; }
    return lo;
  }

  function setFrame(k) {
    k = Math.max(0, Math.min(ep.n - 1, Math.round(k)));
    frame = k;
    const p = vec(ep.drone_pos, k, 3), q = vec(ep.drone_quat, k, 4), b = vec(ep.ball_pos, k, 3);
    drone.position.set(p[0], p[1], p[2]);
    drone.quaternion.set(q[1], q[2], q[3], q[0]);
    ball.position.set(b[0], b[1], b[2]);
    for (let j = 0; j < TRAIL; j++) {
      const s = Math.max(0, k - (TRAIL - 1) + j);
      const c = vec(ep.ball_pos, s, 3);
      trailPos.set(c, 3 * j);
      const col = BG.clone().lerp(trailHead, j / (TRAIL - 1));
      trailCol.set([col.r, col.g, col.b], 3 * j);
    }
    trailGeo.attributes.position.needsUpdate = true;
    trailGeo.attributes.color.needsUpdate = true;
    trailGeo.computeBoundingSphere();
    // contact marks on the racket (body frame), for the contacts so far
    const nc = countUpTo(ep.contacts.index, k);
    while (marks.children.length > nc) marks.remove(marks.children[marks.children.length - 1]);
    for (let j = marks.children.length; j < nc; j++) {
      const xy = ep.contacts.racket_xy[j];
      const m = new THREE.Mesh(markGeo, markMat[ep.contacts.kind[j]]);
      m.position.set(xy[0], xy[1], geo.racket_offset + 0.003);
      marks.add(m);
    }
    slider.value = String(k);
    const na = countUpTo(ep.apexes.index, k);
    let apexText = "no apex yet";
    if (na > 0) {
      const z = ep.apexes.z[na - 1];
      const centre = (ep.apex_window[0] + ep.apex_window[1]) / 2;
      const inside = z >= ep.apex_window[0] && z <= ep.apex_window[1];
      apexText = "last apex " + z.toFixed(2) + " m, error " + ((z - centre) * 100).toFixed(1) +
        " cm from the window centre (" + (inside ? "inside" : "outside") + ")";
    }
    $("readout").textContent = "t = " + (k * ep.dt).toFixed(2) + " s / " + ((ep.n - 1) * ep.dt).toFixed(2) +
      " s   successful hits " + countUpTo(ep.success_index, k) + "   hits " + countUpTo(ep.hit_index, k) +
      "   " + apexText;
  }

  function resize() {
    const w = view.clientWidth, h = view.clientHeight;
    renderer.setSize(w, h, true);
    camera.aspect = w / Math.max(1, h);
    camera.updateProjectionMatrix();
  }

  function tick(now) {
    if (last === null) last = now;
    const dtReal = Math.min(0.1, (now - last) / 1000);
    last = now;
    if (playing) {
      clock += dtReal * parseFloat(speedSel.value);
      let k = Math.floor(clock / ep.dt);
      if (k >= ep.n - 1) { k = ep.n - 1; setPlaying(false); }
      if (k !== frame) setFrame(k);
    }
    controls.update();
    renderer.render(scene, camera);
    requestAnimationFrame(tick);
  }

  function setPlaying(on) {
    playing = on;
    if (on && frame >= ep.n - 1) { frame = 0; }
    clock = frame * ep.dt;
    playBtn.textContent = on ? "pause" : "play";
  }

  data.episodes.forEach((e, i) => {
    const o = document.createElement("option");
    o.value = String(i);
    o.textContent = e.label;
    epSel.appendChild(o);
  });
  epSel.parentElement.style.display = data.episodes.length > 1 ? "" : "none";
  epSel.addEventListener("change", () => selectEpisode(parseInt(epSel.value, 10)));
  slider.addEventListener("input", () => { setFrame(parseInt(slider.value, 10)); clock = frame * ep.dt; });
  playBtn.addEventListener("click", () => setPlaying(!playing));
  window.addEventListener("keydown", (e) => { if (e.code === "Space" && e.target === document.body) { e.preventDefault(); setPlaying(!playing); } });
  window.addEventListener("resize", resize);

  const autoplay = !/[?&]paused/.test(window.location.search) && data.autoplay !== false;
  selectEpisode(0);
  setPlaying(autoplay);
  resize();
  renderer.render(scene, camera);
  requestAnimationFrame(tick);
  status.textContent = "";

  window.jugglerlViewer = {
    episodes: data.episodes.length,
    get frames() { return ep.n; },
    get frame() { return frame; },
    setFrame: (k) => { setPlaying(false); setFrame(k); renderer.render(scene, camera); return frame; },
    selectEpisode: (i) => { selectEpisode(i); renderer.render(scene, camera); },
    ballPosition: () => [ball.position.x, ball.position.y, ball.position.z],
    dronePosition: () => [drone.position.x, drone.position.y, drone.position.z],
    contactMarks: () => marks.children.length,
    readout: () => $("readout").textContent,
    view: (eye, target) => { camera.position.set(...eye); controls.target.set(...target); controls.update();
      renderer.render(scene, camera); },
    three: THREE.REVISION,
    ready: true,
  };
})();
