// The replay of a run (see replay.rs): reads the run from #run and draws,
// at each frame, the cars, the lights, the markers and faults that have
// happened, and the panel, for the time `now`.
'use strict';
(function () {
  const run = JSON.parse(document.getElementById('run').textContent);
  const NS = 'http://www.w3.org/2000/svg';
  const V = run.vertices;
  // The run's end: its makespan, or for a live run the latest time heard.
  let end = Math.max(run.makespan, 0.001);
  const map = document.querySelector('.map svg');
  const live = document.getElementById('live');
  const mk = (tag, attrs, parent) => {
    const e = document.createElementNS(NS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  };
  const fmt = (t) => t.toFixed(1) + ' s';
  const byName = {};
  V.forEach((v, i) => { byName[v.name] = i; });

  // The last index of `list` whose time (`key(item)`) is at most `t`, or -1.
  function lastAt(list, t, key) {
    let lo = 0, hi = list.length - 1, found = -1;
    while (lo <= hi) {
      const mid = (lo + hi) >> 1;
      if (key(list[mid]) <= t) { found = mid; lo = mid + 1; } else hi = mid - 1;
    }
    return found;
  }

  // Lights: a bar for the east-west approaches above each intersection, one
  // for the north-south ones beside it, green or red.
  const cycle = Math.max(run.lights.cycle_ms, 2);
  const lights = [];
  V.forEach((v, i) => {
    if (v.kind !== 'intersection') return;
    const g = mk('g', { class: 'light', 'data-vertex': v.name }, live);
    const ew = mk('rect', { x: v.x - 8, y: v.y - 13, width: 16, height: 4, rx: 1 }, g);
    const ns = mk('rect', { x: v.x + 9, y: v.y - 8, width: 4, height: 16, rx: 1 }, g);
    lights.push({ i, g, ew, ns, last: null });
  });
  function drawLights(t) {
    const ms = Math.floor(t * 1000);
    for (const l of lights) {
      const phase = run.lights.phase_ms[l.i] || 0;
      // A live run's lights are what the station last published.
      const green = run.live ? liveLights[l.i] === true : (ms + phase) % cycle < cycle / 2;
      if (green === l.last) continue;
      l.last = green;
      l.ew.setAttribute('fill', green ? '#2a7' : '#d33');
      l.ns.setAttribute('fill', green ? '#d33' : '#2a7');
      l.g.setAttribute('data-east-west', green ? 'green' : 'red');
    }
  }

  const liveLights = {};

  // Faults on the map: a red cross where and when each happened.
  const faultMarks = [];
  function addFaultMark(f) {
    const v = V[byName[f.vertex]];
    if (!v) return;
    const g = mk('g', { class: 'fault future', 'data-kind': f.kind, 'data-car': f.car, 'data-vertex': f.vertex }, live);
    mk('path', { d: `M${v.x - 9},${v.y - 9} l18,18 m0,-18 l-18,18`, stroke: '#d00', 'stroke-width': 4 }, g);
    mk('title', {}, g).textContent = `${fmt(f.t)}: ${f.what}`;
    faultMarks.push({ f, g });
  }
  run.faults.forEach(addFaultMark);

  // Radio losses: at each vertex where frames were lost, how many so far.
  const lossAt = {};
  for (const [, v] of run.losses) {
    if (lossAt[v] || !V[byName[v]]) continue;
    const p = V[byName[v]];
    const g = mk('g', { class: 'loss future', 'data-vertex': v }, live);
    const text = mk('text', { x: p.x - 14, y: p.y + 4, 'text-anchor': 'end', fill: '#d00', 'font-size': 11, 'font-weight': 'bold', stroke: '#fff', 'stroke-width': 3, 'paint-order': 'stroke' }, g);
    lossAt[v] = { g, text, shown: -1 };
  }
  function drawLosses(t) {
    const sums = {};
    const n = lastAt(run.losses, t, (x) => x[0]) + 1;
    for (let i = 0; i < n; i++) sums[run.losses[i][1]] = (sums[run.losses[i][1]] || 0) + run.losses[i][2];
    for (const v in lossAt) {
      const x = lossAt[v], k = sums[v] || 0;
      if (k === x.shown) continue;
      x.shown = k;
      x.g.classList.toggle('future', k === 0);
      x.g.dataset.lost = k;
      x.text.textContent = `${k} lost`;
    }
  }

  // The cars: a dot in the car's colour, offset a little by its index so
  // that cars at one place stay apart, its name beside it for small teams.
  const many = run.cars.length > 16;
  const cars = run.cars.map((c, k) => {
    const g = mk('g', { class: 'car', 'data-car': c.name }, live);
    const dot = mk('circle', { r: many ? 5 : 7, fill: c.color, stroke: '#fff', 'stroke-width': 2 }, g);
    mk('title', {}, g).textContent = c.name;
    let label = null;
    if (!many) {
      // Names of cars at one place around it: above right, above left,
      // below right, below left.
      const [x, y, anchor] = [[9, -8, 'start'], [-9, -8, 'end'], [9, 17, 'start'], [-9, 17, 'end']][k % 4];
      label = mk('text', { x, y, 'text-anchor': anchor, fill: c.color, 'font-weight': 'bold', 'font-size': 12, stroke: '#fff', 'stroke-width': 3, 'paint-order': 'stroke' }, g);
      label.textContent = c.name;
    }
    const dx = ((k % 3) - 1) * 5, dy = ((Math.floor(k / 3) % 3) - 1) * 5;
    return { c, k, g, dot, dx, dy, last: null };
  });

  // Where car `c` is at `t` and its moment there.
  function where(c, t) {
    const tr = c.track;
    const i = lastAt(tr, t, (m) => m[0]);
    if (i < 0) {
      const v = V[c.start];
      return { x: v.x, y: v.y, m: null, vertex: v.name };
    }
    const m = tr[i], next = tr[i + 1];
    const a = V[m[1]];
    if (m[2] < 0) return { x: a.x, y: a.y, m, vertex: a.name };
    const b = V[m[2]];
    let f = m[3];
    if (m[4] && next) {
      const fEnd = next[1] === m[2] ? 1 : (next[1] === m[1] && next[2] === m[2] ? next[3] : m[3]);
      const span = next[0] - m[0];
      f = span > 0 ? m[3] + (fEnd - m[3]) * Math.min(1, (t - m[0]) / span) : fEnd;
    }
    return { x: a.x + (b.x - a.x) * f, y: a.y + (b.y - a.y) * f, m, vertex: f < 0.5 ? a.name : b.name };
  }

  // The panel's rows, one per car.
  const tbody = document.querySelector('#cars tbody');
  const rows = run.cars.map((c) => {
    const tr = document.createElement('tr');
    tr.dataset.car = c.name;
    const cells = {};
    for (const k of ['name', 'step', 'phase', 'primitive', 'until', 'action', 'at']) {
      const td = document.createElement('td');
      td.className = k;
      tr.appendChild(td);
      cells[k] = td;
    }
    cells.name.textContent = c.name;
    cells.name.style.color = c.color;
    tbody.appendChild(tr);
    return { tr, cells, last: '' };
  });
  const seenNames = (bits) => run.interrupts.filter((_, i) => bits & (1 << i)).join(', ');

  // The cars at `t`; their rows too when `panel`.
  function drawCars(t, panel) {
    for (const car of cars) {
      const p = where(car.c, t);
      // Set only when it moved: a car that waits costs the frame nothing.
      const tf = `translate(${(p.x + car.dx).toFixed(1)},${(p.y + car.dy).toFixed(1)})`;
      if (tf !== car.tf) {
        car.tf = tf;
        car.g.setAttribute('transform', tf);
      }
      if (car.last !== p.vertex) {
        car.last = p.vertex;
        car.g.setAttribute('data-vertex', p.vertex);
      }
      // A live run's car whose liveliness token is gone: shown down.
      const down = (car.c.downs || []).some(([a, b]) => a <= t && (b === null || t < b));
      if (down !== car.down) {
        car.down = down;
        car.g.classList.toggle('down', down);
        car.g.dataset.down = String(down);
      }
      if (!panel) continue;
      const m = p.m;
      const row = rows[car.k];
      const step = m && m[6] >= 0 ? car.c.steps[m[6]] : null;
      const phase = m ? m[5] : 'ready';
      const key = `${phase}|${m ? m[6] : -1}|${m ? m[7] : 0}|${p.vertex}`;
      if (key === row.last) continue;
      row.last = key;
      car.g.setAttribute('data-phase', phase);
      row.tr.dataset.phase = phase;
      row.cells.step.textContent = m && m[6] >= 0 ? `${m[6] + 1} of ${car.c.steps.length}` : '';
      row.cells.phase.textContent = phase;
      row.cells.primitive.textContent = step ? `${step.primitive} to ${step.vertex}` : '';
      row.cells.until.textContent = step ? step.until + (m[7] ? ` (seen: ${seenNames(m[7])})` : '') : '';
      row.cells.action.textContent = step ? step.action : '';
      row.cells.at.textContent = p.vertex;
    }
  }

  // Services and meetings, listed once they happened; their markers on
  // the map (drawn by the picture, `data-n`) shown then too.
  const markList = document.getElementById('marks');
  const mapMarks = {};
  for (const g of document.querySelectorAll('.map svg.marks g.service, .map svg.marks g.meeting')) mapMarks[g.dataset.n] = g;
  const marksLayer = document.querySelector('.map svg.marks');
  const marks = [];
  function markText(m) {
    const who = m.meeting ? `meeting of ${m.cars.join(', ')}` : `by ${m.cars.join(', ')}`;
    const until = m.end === null ? (run.live ? '' : ', never ended') : `-${m.end.toFixed(1)} s`;
    return `${m.t.toFixed(1)}${until}: ${m.request} at ${m.vertex}, ${who}` + (m.waits ? ` (${m.waits})` : '');
  }
  function addMark(m) {
    const li = document.createElement('li');
    li.dataset.request = m.request;
    li.dataset.vertex = m.vertex;
    li.dataset.t = m.t;
    li.className = (m.meeting ? 'meeting' : 'service') + ' future';
    li.textContent = markText(m);
    markList.appendChild(li);
    let g = mapMarks[String(m.n)];
    const v = V[byName[m.vertex]];
    if (!g && v && marksLayer) {
      // A live run's marker, drawn as the picture draws them.
      const x = v.x - 18, y = v.y + 16 + 17 * marks.filter((o) => o.m.vertex === m.vertex).length;
      g = mk('g', { class: (m.meeting ? 'meeting' : 'service') + ' future', 'data-n': m.n, 'data-request': m.request, 'data-vertex': m.vertex, 'data-t': m.t }, marksLayer);
      const car = run.cars.find((c) => c.name === m.cars[0]);
      if (m.meeting) mk('path', { d: `M${x},${y - 8} L${x + 8},${y} L${x},${y + 8} L${x - 8},${y} z`, fill: '#222' }, g);
      else mk('circle', { cx: x, cy: y, r: 7, fill: car ? car.color : '#222' }, g);
      mk('text', { x, y: y + 3, fill: '#fff', 'font-size': 9, 'text-anchor': 'middle' }, g).textContent = m.n;
      mk('text', { x: x + 11, y: y + 4, fill: '#222' }, g).textContent = `${m.request} ${m.t.toFixed(1)} s`;
    }
    const x = { m, li, g, shown: null };
    marks.push(x);
    return x;
  }
  run.marks.forEach(addMark);
  const faultList = document.getElementById('faults');
  const faultItems = [];
  function addFaultItem(f) {
    const li = document.createElement('li');
    li.className = 'future';
    li.dataset.kind = f.kind;
    li.dataset.car = f.car;
    li.textContent = `${f.t.toFixed(1)} s: ${f.what}`;
    faultList.appendChild(li);
    faultItems.push({ f, li });
  }
  run.faults.forEach(addFaultItem);
  const noFault = faultList.querySelector('.none');
  let shownFaults = -1;
  function drawEvents(t) {
    for (const x of marks) {
      const shown = x.m.t <= t;
      if (shown === x.shown) continue;
      x.shown = shown;
      x.li.classList.toggle('future', !shown);
      if (x.g) x.g.classList.toggle('future', !shown);
    }
    const faults = lastAt(run.faults, t, (f) => f.t) + 1;
    if (faults !== shownFaults) {
      shownFaults = faults;
      faultItems.forEach((x, i) => x.li.classList.toggle('future', i >= faults));
      for (const x of faultMarks) x.g.classList.toggle('future', x.f.t > t);
      noFault.style.display = faults > 0 ? 'none' : '';
    }
  }

  // The word, the task's state, the radio, the verdict.
  const wordEl = document.getElementById('word');
  const stateEl = document.getElementById('state');
  const radioEl = document.getElementById('radio');
  const verdictEl = document.getElementById('verdict');
  let lastWord = -2, lastRadio = '';
  function drawWord(t, ended) {
    const n = lastAt(run.word, t, (w) => w.t) + 1;
    if (n !== lastWord) {
      lastWord = n;
      const letters = run.word.slice(0, n).map((w) => w.request);
      wordEl.dataset.word = letters.join(' ');
      wordEl.textContent = letters.length ? letters.join(' ') : '(nothing served yet)';
      wordEl.title = run.word.slice(0, n).map((w) => `${w.request} at ${fmt(w.t)}`).join('\n');
      const s = n > 0 ? run.word[n - 1] : run.initial;
      stateEl.textContent = s.state;
      stateEl.dataset.accepting = String(s.accepting);
    }
    // Redrawn when the count in force changes, or the run ends (the
    // firmware's refusals are told then).
    const i = lastAt(run.radio, t, (x) => x[0]);
    const key = `${i} ${ended}`;
    if (key !== lastRadio && !run.live) {
      lastRadio = key;
      const x = i >= 0 ? run.radio[i] : [0, 0, 0, 0, 0, 0];
      radioEl.dataset.sent = x[1];
      radioEl.dataset.lost = x[3];
      radioEl.textContent = `${x[1]} frames sent, ${x[2]} copies delivered, ${x[3]} lost, ${x[4]} duplicated, ${x[5]} sent out of range`
        + (ended ? `, ${run.refused} refused by the firmware` : '');
    }
    if (ended) {
      verdictEl.dataset.verdict = run.verdict;
      verdictEl.textContent = `${run.verdict}: the task ${run.accepted ? 'accepts' : 'rejects'} the team's word; the run ${run.outcome === 'completed' ? 'completed' : 'ended in a ' + run.outcome} at ${fmt(run.makespan)}`;
    } else {
      delete verdictEl.dataset.verdict;
      verdictEl.textContent = run.live
        ? `live: ${fmt(end)} so far${run.ended ? ' (ended)' : ''}`
        : `running (the run ends at ${fmt(run.makespan)})`;
    }
  }

  // The timeline: a row per car with its waits (light) and services
  // (full), meetings as diamonds, faults as red crosses; a cursor at `now`.
  const tl = document.getElementById('timeline');
  const W = Math.max(600, tl.parentElement.clientWidth - 4), left = 60, rh = Math.max(4, Math.min(14, 420 / Math.max(1, run.cars.length)));
  // A row per car, and one for the radio's losses.
  const lossRow = 18 + rh * run.cars.length;
  const H = lossRow + (run.losses.length ? rh + 4 : 0) + 6;
  tl.setAttribute('viewBox', `0 0 ${W} ${H}`);
  tl.setAttribute('height', H);
  const tx = (t) => left + (W - left - 10) * Math.min(1, t / end);
  // Draws the timeline (again, for a live run whose end moved).
  function buildTimeline() {
  tl.replaceChildren();
  for (let s = 0; s <= 10; s++) {
    const t = end * s / 10;
    mk('line', { x1: tx(t), x2: tx(t), y1: 14, y2: H, stroke: '#ddd' }, tl);
    mk('text', { x: tx(t), y: 10, 'text-anchor': 'middle', fill: '#666' }, tl).textContent = t.toFixed(0) + ' s';
  }
  run.cars.forEach((c, k) => {
    const y = 18 + k * rh;
    if (rh >= 9) mk('text', { x: 4, y: y + rh - 3, fill: c.color }, tl).textContent = c.name;
    for (const s of c.services) {
      const t1 = s.end === null ? end : s.end;
      if (s.waiting_since !== null && s.waiting_since < s.t) {
        mk('rect', { x: tx(s.waiting_since), y: y + 2, width: Math.max(1, tx(s.t) - tx(s.waiting_since)), height: rh - 4, fill: c.color, opacity: 0.25 }, tl);
      }
      const bar = mk('rect', { class: 'service', x: tx(s.t), y: y + 1, width: Math.max(2, tx(t1) - tx(s.t)), height: rh - 2, fill: c.color }, tl);
      mk('title', {}, bar).textContent = `${c.name}: ${s.request} at ${s.vertex}, ${fmt(s.t)}` + (s.waiting_since !== null ? ` (waited from ${fmt(s.waiting_since)})` : '');
    }
    if (c.done_at !== null) mk('path', { d: `M${tx(c.done_at)},${y + 1} v${rh - 2}`, stroke: '#222', 'stroke-width': 2 }, tl);
  });
  for (const m of run.marks) {
    if (!m.meeting) continue;
    for (const name of m.cars) {
      const k = run.cars.findIndex((c) => c.name === name);
      const x = tx(m.t), y = 18 + k * rh + rh / 2, r = Math.max(2, rh / 2 - 1);
      mk('path', { class: 'meeting', d: `M${x},${y - r} l${r},${r} l${-r},${r} l${-r},${-r} z`, fill: '#222' }, tl);
    }
  }
  for (const f of run.faults) {
    const k = run.cars.findIndex((c) => c.name === f.car);
    const x = tx(f.t), y = 18 + Math.max(0, k) * rh;
    const g = mk('path', { class: 'fault', d: `M${x - 4},${y} l8,${rh} m0,${-rh} l-8,${rh}`, stroke: '#d00', 'stroke-width': 2 }, tl);
    mk('title', {}, g).textContent = f.what;
  }
  if (run.losses.length) {
    if (rh >= 9) mk('text', { x: 4, y: lossRow + rh - 3, fill: '#d00' }, tl).textContent = 'lost';
    for (const [t, v, k] of run.losses) {
      const tick = mk('path', { class: 'loss', d: `M${tx(t)},${lossRow + 1} v${rh - 2}`, stroke: '#d00', 'stroke-width': 1.5 }, tl);
      mk('title', {}, tick).textContent = `${k} radio cop${k === 1 ? 'y' : 'ies'} lost at ${v}, ${fmt(t)}`;
    }
  }
  }
  buildTimeline();
  // The cursor: an element of its own over the timeline, moved without
  // repainting it.
  const cursor = document.getElementById('cursor');
  const placeCursor = (t) => { cursor.style.left = (100 * tx(t) / W).toFixed(2) + '%'; };

  // The legend.
  const lg = document.getElementById('legend');
  const rowsLegend = [
    [(y) => mk('circle', { cx: 10, cy: y - 4, r: 6, fill: '#1f77b4', stroke: '#fff', 'stroke-width': 2 }), 'a car, now (its whole path is the faint line)'],
    [(y) => mk('circle', { cx: 10, cy: y - 4, r: 4, fill: '#1f77b4' }), "a car's start"],
    [(y) => mk('rect', { x: 2, y: y - 7, width: 16, height: 4, fill: '#2a7' }), 'light: east-west bar, north-south bar'],
    [(y) => mk('circle', { cx: 10, cy: y - 4, r: 7, fill: '#888' }), 'n: a service, numbered in order of time'],
    [(y) => mk('path', { d: `M10,${y - 12} l8,8 l-8,8 l-8,-8 z`, fill: '#222' }), 'n: a meeting (a shared request, served together)'],
    [(y) => mk('circle', { cx: 10, cy: y - 4, r: 9, fill: 'none', stroke: '#2a7', 'stroke-dasharray': '3,2' }), 'robots here can talk (wait-and-leave)'],
    [(y) => mk('text', { x: 2, y, fill: '#06c', 'font-weight': 'bold' }), 'a request where it occurs, and who serves it'],
    [(y) => mk('path', { d: `M2,${y - 10} l14,14 m0,-14 l-14,14`, stroke: '#d00', 'stroke-width': 3 }), 'a fault, a deadlock or a safety violation'],
    [(y) => mk('text', { x: 0, y, fill: '#d00', 'font-weight': 'bold' }), 'radio copies lost at that place so far'],
    [(y) => mk('rect', { x: 2, y: y - 9, width: 16, height: 9, fill: '#1f77b4', opacity: 0.25 }), 'timeline: waiting at a meeting; full: serving'],
  ];
  rowsLegend.forEach(([draw, what], i) => {
    const y = 16 + i * 20;
    const e = draw(y);
    if (e.tagName === 'text') e.textContent = e.getAttribute('fill') === '#d00' ? '3 lost' : 'L1';
    lg.appendChild(e);
    mk('text', { x: 44, y, fill: '#222' }, lg).textContent = what;
  });

  // Time, controls, frames.
  const slider = document.getElementById('slider');
  const clock = document.getElementById('clock');
  const play = document.getElementById('play');
  const speed = document.getElementById('speed');
  slider.max = end;
  slider.step = Math.max(0.01, end / 2000);
  let now = 0, playing = false, lastFrame = null;
  // Frames drawn while playing, the real seconds they took, and the time
  // the script spent drawing them (the rest is the browser's layout and
  // painting).
  const stats = { frames: 0, seconds: 0, fps: 0, script_ms: 0 };
  window.replay = { stats, seek: (t) => { pause(); draw(t); }, play: () => start() };

  // Draws the replay at `t`: the map at every frame, the panel (its text
  // costs the browser a layout) at most ten times a second while playing.
  let panelAt = -Infinity;
  function draw(t) {
    now = Math.max(0, Math.min(end, t));
    const ended = now >= end && (!run.live || run.ended === true);
    const wall = performance.now();
    const panel = !playing || ended || wall - panelAt >= 100;
    if (panel) panelAt = wall;
    drawLights(now);
    drawCars(now, panel);
    if (panel) {
      drawEvents(now);
      drawWord(now, ended);
      drawLosses(now);
      // The clock's text is redrawn with the panel (a rewrite costs a
      // layout), the slider and the timeline's cursor every frame.
      clock.textContent = `${now.toFixed(1)} s of ${run.makespan.toFixed(1)} s`;
      clock.dataset.t = now.toFixed(3);
    }
    placeCursor(now);
    slider.value = now;
    // Changed only when it changes: an attribute of the body restyles the page.
    if (document.body.dataset.ended !== String(ended)) document.body.dataset.ended = String(ended);
  }
  function frame(ts) {
    if (!playing) return;
    if (lastFrame !== null) {
      const dt = (ts - lastFrame) / 1000;
      stats.frames += 1;
      stats.seconds += dt;
      stats.fps = stats.seconds > 0 ? stats.frames / stats.seconds : 0;
      const t0 = performance.now();
      draw(now + dt * Number(speed.value));
      stats.script_ms += performance.now() - t0;
    }
    lastFrame = ts;
    if (now >= end) {
      pause();
      document.body.dataset.fps = stats.fps.toFixed(1);
      return;
    }
    requestAnimationFrame(frame);
  }
  function start() {
    if (now >= end) draw(0);
    playing = true;
    lastFrame = null;
    play.textContent = 'pause';
    requestAnimationFrame(frame);
  }
  function pause() {
    playing = false;
    play.textContent = 'play';
  }
  play.addEventListener('click', () => {
    if (run.live) {
      following = !following;
      play.textContent = following ? 'pause' : 'follow';
      draw(following ? end : now);
    } else if (playing) pause(); else start();
  });
  slider.addEventListener('input', () => {
    pause();
    following = false;
    if (run.live) play.textContent = 'follow';
    draw(Number(slider.value));
  });
  tl.addEventListener('click', (e) => {
    const r = tl.getBoundingClientRect();
    const x = (e.clientX - r.left) * W / r.width;
    pause();
    draw((x - left) / (W - left - 10) * end);
  });

  // `#speed=25&play` starts playing at 25×; `#t=12.5` opens at 12.5 s.
  const params = new URLSearchParams(location.hash.slice(1));
  if (params.has('speed')) {
    const o = document.createElement('option');
    o.value = params.get('speed');
    o.textContent = o.value + '×';
    speed.appendChild(o);
    speed.value = o.value;
  }
  // A live run: the events as the station sees them (server-sent, a JSON
  // array of events a message), the page following the latest moment
  // until the slider moves it back ("follow" comes back to it).
  let following = run.live;
  if (run.live) {
    play.textContent = 'pause';
    // The station sees neither the cars' radio nor their speed-up.
    speed.parentElement.style.display = 'none';
    radioEl.textContent = "the station does not hear the cars' radio";
    const carOf = (name) => run.cars.find((c) => c.name === name);
    const vertexOf = (c) => (c.track.length ? c.track[c.track.length - 1][1] : c.start);
    const meetings = {};
    const addFault = (f) => {
      run.faults.push(f);
      addFaultMark(f);
      addFaultItem(f);
    };
    const apply = (e) => {
      end = Math.max(end, e.t);
      run.makespan = end;
      const c = e.car === undefined ? null : carOf(e.car);
      if (e.car !== undefined && !c) return;
      const last = c && c.track.length ? c.track[c.track.length - 1] : null;
      const step = last ? last[6] : -1;
      const moment = (phase, vertex, k) => c.track.push([e.t, vertex, -1, 0, 0, phase, k, 0]);
      switch (e.kind) {
        case 'started': moment('moving', vertexOf(c), e.step); break;
        case 'reached': moment('reached', byName[e.vertex], e.step); break;
        case 'service_start': {
          moment(e.occurrence === null ? 'serving' : 'servicing-shared', byName[e.vertex], step);
          c.services.push({ request: e.request, vertex: e.vertex, t: e.t, end: null, waiting_since: null });
          const key = e.occurrence === null ? null : `${e.request}#${e.occurrence}`;
          if (key !== null && meetings[key]) {
            meetings[key].m.cars.push(c.name);
            meetings[key].li.textContent = markText(meetings[key].m);
          } else {
            const m = { n: marks.length + 1, t: e.t, end: null, request: e.request, vertex: e.vertex, meeting: key !== null, cars: [c.name], waits: '' };
            run.marks.push(m);
            const x = addMark(m);
            if (key !== null) meetings[key] = x;
          }
          break;
        }
        case 'service_end': {
          const s = [...c.services].reverse().find((x) => x.request === e.request && x.end === null);
          if (s) s.end = e.t;
          moment('moving', vertexOf(c), step);
          break;
        }
        case 'done': moment('done', vertexOf(c), -1); c.done_at = e.t; break;
        case 'timeout': case 'gave_up': case 'aborted': case 'reflash': {
          const what = {
            timeout: `${e.car}: step ${e.step} to ${e.vertex} timed out`,
            gave_up: `${e.car} gave its plan up at step ${e.step}`,
            aborted: `${e.car} stopped its plan (aborted)`,
            reflash: `${e.car} re-flashed: resumes at step ${e.step} (${e.vertex})`,
          }[e.kind];
          addFault({ t: e.t, kind: e.kind, car: e.car, vertex: e.vertex || V[vertexOf(c)].name, what });
          break;
        }
        case 'down':
          (c.downs = c.downs || []).push([e.t, null]);
          addFault({ t: e.t, kind: 'down', car: e.car, vertex: e.vertex, what: `${e.car} is down (its liveliness token is gone)` });
          break;
        case 'up': {
          const d = (c.downs || []).find((x) => x[1] === null);
          if (d) d[1] = e.t;
          break;
        }
        case 'light': liveLights[byName[e.vertex]] = e.east_west; break;
        case 'word': run.word.push({ t: e.t, request: e.request, state: e.state, accepting: e.accepting }); break;
        case 'end':
          run.ended = true;
          run.verdict = e.verdict;
          run.accepted = e.accepted;
          run.outcome = e.verdict === 'satisfied' ? 'completed' : e.verdict;
          break;
        default: break;
      }
    };
    let builtAt = 0;
    const source = new EventSource('events');
    source.onmessage = (message) => {
      for (const e of JSON.parse(message.data)) apply(e);
      slider.max = end;
      slider.step = Math.max(0.01, end / 2000);
      if (performance.now() - builtAt > 1000 || run.ended) {
        builtAt = performance.now();
        buildTimeline();
      }
      panelAt = -Infinity;
      draw(following ? end : now);
      document.body.dataset.live = run.ended ? 'ended' : 'live';
      if (run.ended) source.close();
    };
  }
  draw(params.has('t') ? Number(params.get('t')) : 0);
  if (params.has('play') && !run.live) start();
})();
