// bcicore live page: frame-locked SSVEP tiles / P300 flashes, robot top view, onsets back.
// Plain JS, no build step. The server decides everything; this page draws frame by frame
// what it was sent and reports the frame time of every stimulus onset.
"use strict";

(function () {
  const MEASURE_FRAMES = 90;        // refresh-rate measurement at start (about 1.5 s)
  const LOG_SIZE = 30000;           // frames kept in the frame log (8 min at 60 Hz)
  const QUEUE_SIZE = 2000;          // messages kept while the socket is closed
  const $ = (id) => document.getElementById(id);

  // the run's token, put in the page by the server (the WebSocket handshake needs it);
  // the address bar loses it (a reload is let in by the cookie the server set)
  const tokenMeta = document.querySelector('meta[name="bcicore-token"]');
  const TOKEN = tokenMeta ? tokenMeta.content : "";
  if (/[?&]token=/.test(location.search)) {
    try { history.replaceState(null, "", location.pathname); } catch (e) { /* keep it */ }
  }
  const store = {   // sessionStorage: per tab, kept over reloads and reconnections
    get: (k) => { try { return sessionStorage.getItem(k); } catch (e) { return null; } },
    set: (k, v) => { try { v ? sessionStorage.setItem(k, v) : sessionStorage.removeItem(k); } catch (e) { /* private mode */ } },
  };
  let tab = store.get("bcicore-tab");
  if (!tab) { tab = Math.random().toString(36).slice(2) + Date.now().toString(36); store.set("bcicore-tab", tab); }

  const app = {
    tab: tab, role: null, paradigm: null, connected: false, connections: 0,
    refreshMeasured: null, refreshRate: null,
    stats: { frames: 0, dropped: 0, doubled: 0, intervals: [] },
    log: [], flashLog: [], screen: null, grid: null, warnings: [], updates: [], errors: [],
    plant: null, room: null, trail: [],
  };
  window.bcicoreApp = app;
  app.frameLog = () => app.log.slice();
  app.clearLog = () => { app.log = []; app.flashLog = []; app.stats.intervals = []; };

  // ---------------------------------------------------------------- connection
  let ws = null, queue = [], backoff = 250, pendingAcks = [];
  function send(msg) {
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify(msg));
    else if (msg.type === "onset" || msg.type === "flashes_done") {
      queue.push(msg); if (queue.length > QUEUE_SIZE) queue.shift();
    }
  }
  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    ws = new WebSocket(proto + "//" + location.host + "/ws?token=" + encodeURIComponent(TOKEN));
    ws.onopen = () => {
      app.connected = true; app.connections += 1; backoff = 250;
      // resume: the key the server gave this tab when it was the controller (its lease)
      ws.send(JSON.stringify({ type: "hello", tab: tab, refresh_measured: app.refreshMeasured,
                               user_agent: navigator.userAgent.slice(0, 500),
                               resume: store.get("bcicore-resume") }));
      const q = queue; queue = []; q.forEach(send);
      status();
    };
    ws.onmessage = (ev) => { try { receive(JSON.parse(ev.data)); } catch (e) { console.error(e); } };
    ws.onclose = () => {
      app.connected = false; status();
      banner("connection lost: reconnecting...", true);
      setTimeout(connect, backoff); backoff = Math.min(2000, backoff * 2);
    };
    ws.onerror = () => { /* onclose follows */ };
  }

  function receive(m) {
    switch (m.type) {
      case "ping": send({ type: "pong", id: m.id, page: performance.now() }); return;
      case "welcome": welcome(m); break;
      case "error":   // a message of ours the server refused (it changed nothing)
        console.warn("bcicore server: " + m.error); app.errors.push(m.error);
        if (!app.role) banner("the server refused this page: " + m.error, true);
        if (app.errors.length > 100) app.errors.shift();
        return;
      case "warning": warn(m.message); break;
      case "room": app.room = m.room; break;
      case "plant": plantState(m); return;
      case "screen": screen(m); cueView(m); break;
      case "grid": grid(m); break;
      case "flashes": flashes(m); break;
      case "flashes_stop": flashesStop(m); break;
      case "decision": decision(m); break;
      case "cursor": cursor(m.cursor); break;
      case "pause": app.grid && (app.grid.paused = m.paused); break;
    }
    if (typeof m.seq === "number") {
      const applied = performance.now();
      pendingAcks.push({ seq: m.seq, applied: applied });
      app.updates.push({ seq: m.seq, type: m.type, applied: applied });
      if (app.updates.length > 5000) app.updates.shift();
    }
    status();
  }

  function welcome(m) {
    app.role = m.role; app.paradigm = m.paradigm;
    store.set("bcicore-resume", m.role === "controller" ? m.resume : null);
    app.warnings = []; $("warnings").innerHTML = "";
    if (m.role === "controller") banner(null);
    else banner("read-only view: another tab controls the stimuli (keys are ignored here)", false);
    $("help").textContent = m.paradigm === "ssvep"
      ? "keys: 1-9 select an option, space pauses the flicker"
      : "keys: arrows move the cursor, Enter selects, space pauses the flashes";
  }
  function banner(text, error) {
    const b = $("banner");
    if (!text) { b.classList.add("hidden"); return; }
    b.textContent = text; b.classList.remove("hidden"); b.classList.toggle("error", !!error);
    if (!error && app.role === "controller") b.classList.add("hidden");
  }
  function warn(text) {
    if (app.warnings.indexOf(text) >= 0) return;
    app.warnings.push(text); console.warn("bcicore: " + text);
    const li = document.createElement("li"); li.textContent = text; $("warnings").appendChild(li);
  }

  // ---------------------------------------------------------------- SSVEP
  // app.screen: the message; ssvep.k: frame index since the screen's onset (frame 0)
  const ssvep = { k: 0, tiles: [], feedbackLeft: 0, next: null, started: false };
  function screen(m) {
    if (app.screen && m.selected && app.role === "controller" && m.feedback > 0) {
      // keep the old tiles, highlight the selection, stop flickering, then show m
      highlight(m.selected.index);
      ssvep.feedbackLeft = Math.max(1, Math.round(m.feedback * (app.refreshRate || 60)));
      ssvep.next = m; ssvep.stopPending = true;
      return;
    }
    const cur = app.screen;
    if (cur && !ssvep.next && m.screen === cur.screen && !m.selected &&
        m.refresh_rate === cur.refresh_rate && !!m.tiles === !!cur.tiles) {
      // the same screen again (reconnect, pause): keep the flicker's frame count
      app.screen = Object.assign({}, m, { tiles: m.tiles || cur.tiles });
      if (!ssvep.paused && m.paused && ssvep.started) {
        ssvep.stopPending = true;             // published on the next frame
        highlight(-1);
      }
      if (ssvep.paused && !m.paused) { ssvep.k = 0; ssvep.started = false; }  // new onset
      ssvep.paused = !!m.paused;
      ssvep.tiles.forEach((t, i) => { if (m.tiles && m.tiles[i]) t.plan = m.tiles[i]; });
      return;
    }
    showScreen(m);
  }
  function showScreen(m) {
    app.screen = m; app.refreshRate = m.refresh_rate || app.refreshRate;
    $("title").textContent = m.title; $("tiles").classList.remove("hidden"); $("grid").classList.add("hidden");
    const box = $("tiles"); box.innerHTML = ""; ssvep.tiles = [];
    m.options.forEach((label, i) => {
      const plan = m.tiles ? m.tiles[i] : null;
      const el = document.createElement("div"); el.className = "tile";
      const stim = document.createElement("div"); stim.className = "stim";
      const lab = document.createElement("div"); lab.className = "label"; lab.textContent = label;
      const fr = document.createElement("div"); fr.className = "freq";
      fr.textContent = (m.freqs[i] !== undefined ? m.freqs[i] + " Hz" : "");
      el.append(stim, lab, fr); box.appendChild(el);
      if (plan && plan.message) { el.classList.add("unrenderable"); fr.textContent = plan.message; warn(plan.message); }
      ssvep.tiles.push({ el: el, stim: stim, plan: plan, level: -1 });
    });
    if (m.selected && !(app.role === "controller" && m.feedback > 0)) highlight(m.selected.index, true);
    ssvep.k = 0; ssvep.started = false; ssvep.paused = !!m.paused;
  }
  // a calibration trial: the cued tile framed, or the fixation cross for rest
  function cueView(m) {
    const c = m.calibration, fix = $("fixation");
    if (!c) { fix.classList.add("hidden"); return; }
    $("title").textContent = m.title;
    const active = c.phase !== "done";
    ssvep.tiles.forEach((t, i) => t.el.classList.toggle("cued", active && i === c.cue));
    fix.classList.toggle("hidden", !(active && c.cue === null));
  }
  function highlight(index, keep) {
    ssvep.tiles.forEach((t, i) => t.el.classList.toggle("selected", i === index));
    if (!keep) ssvep.tiles.forEach((t) => { t.stim.style.backgroundColor = "rgb(0,0,0)"; t.level = 0; });
  }
  function ssvepFrame(t) {
    if (!app.screen) return;
    if (ssvep.next) {                       // feedback: selection shown, no flicker
      if (ssvep.stopPending) {
        ssvep.stopPending = false;
        send({ type: "onset", kind: "ssvep_stop", screen: app.screen.screen, t: t, frames: ssvep.k });
      }
      if (--ssvep.feedbackLeft <= 0) { const n = ssvep.next; ssvep.next = null; showScreen(n); }
      return;
    }
    if (ssvep.stopPending && app.role === "controller") {
      ssvep.stopPending = false;
      send({ type: "onset", kind: "ssvep_stop", screen: app.screen.screen, t: t, frames: ssvep.k });
    }
    if (app.role !== "controller" || !app.screen.tiles || ssvep.paused || app.screen.paused) return;
    const k = ssvep.k++;
    if (k === 0) {
      ssvep.started = true;
      send({ type: "onset", kind: "ssvep_start", screen: app.screen.screen, t: t,
             state: app.screen.state, options: app.screen.options, freqs: app.screen.freqs });
    }
    const row = [app.screen.screen, k, t];
    const lv = [];
    for (const tile of ssvep.tiles) {
      const p = tile.plan;
      if (!p || !p.levels.length) { row.push(null); lv.push(null); continue; }
      const i = k % p.levels.length, level = p.levels[i];
      if (level !== tile.level) { tile.stim.style.backgroundColor = "rgb(" + level + "," + level + "," + level + ")"; tile.level = level; }
      row.push(p.luminance[i]); lv.push(level);
    }
    app.log.push(row.concat(lv)); if (app.log.length > LOG_SIZE) app.log.shift();
  }

  // ---------------------------------------------------------------- P300
  const p300 = { cells: [], plan: null, fk: 0, decodedLeft: 0 };
  function grid(m) {
    app.grid = m; app.refreshRate = m.refresh_rate || app.refreshRate;
    $("title").textContent = m.title || "P300 command grid";
    $("grid").classList.remove("hidden"); $("tiles").classList.add("hidden");
    const box = $("grid"); box.innerHTML = ""; p300.cells = [];
    box.style.gridTemplateColumns = "repeat(" + m.labels[0].length + ", 120px)";
    m.labels.forEach((row, r) => { p300.cells.push([]); row.forEach((label, c) => {
      const el = document.createElement("div"); el.className = "cell"; el.textContent = label;
      box.appendChild(el); p300.cells[r].push(el); }); });
    cursor(m.cursor); p300.lit = null;
    if (m.last) decision(m.last, true);
    const cue = m.calibration && m.calibration.cell;  // a calibration: the cued cell framed
    if (cue && p300.cells[cue[0]]) p300.cells[cue[0]][cue[1]].classList.add("cued");
  }
  function cursor(rc) {
    p300.cells.forEach((row, r) => row.forEach((el, c) => el.classList.toggle("cursor", r === rc[0] && c === rc[1])));
  }
  function flashes(m) {
    if (app.role !== "controller") return;
    p300.plan = m; p300.fk = 0; p300.lit = null;
  }
  function flashesStop(m) {  // decided before the schedule's end: the rest is not played
    if (!p300.plan || p300.plan.id !== m.id) return;
    if (p300.lit) { lightCode(p300.lit, false); p300.lit = null; }
    p300.plan = null;
  }
  function lightCode(code, on) {
    const cells = code ? app.grid.cells[String(code)] : [];
    (cells || []).forEach((rc) => p300.cells[rc[0]][rc[1]].classList.toggle("flash", on));
  }
  function p300Frame(t) {
    if (p300.decodedLeft > 0 && --p300.decodedLeft === 0) {
      p300.cells.forEach((row) => row.forEach((el) => el.classList.remove("decoded")));
    }
    const m = p300.plan;
    if (!m || app.role !== "controller") return;
    const fk = p300.fk++, soa = m.on_frames + m.off_frames, j = Math.floor(fk / soa), phase = fk % soa;
    if (j >= m.codes.length) {
      if (p300.lit) { lightCode(p300.lit, false); p300.lit = null; }
      send({ type: "flashes_done", id: m.id }); p300.plan = null; return;
    }
    const code = phase < m.on_frames ? m.codes[j] : 0;
    if (code !== p300.lit) {
      if (p300.lit) lightCode(p300.lit, false);
      if (code) lightCode(code, true);
      p300.lit = code || null;
    }
    if (phase === 0) send({ type: "onset", kind: "flash", id: m.id, index: j, code: m.codes[j], t: t, frame: fk });
    app.flashLog.push([m.id, fk, t, code]); if (app.flashLog.length > LOG_SIZE) app.flashLog.shift();
  }
  function decision(m, quiet) {
    p300.cells.forEach((row, r) => row.forEach((el, c) => el.classList.toggle("decoded", r === m.cell[0] && c === m.cell[1])));
    p300.decodedLeft = Math.round((app.grid && app.grid.feedback || 1.0) * (app.refreshRate || 60));
    const d = $("decision"); d.classList.remove("hidden");
    d.innerHTML = "";
    const b = document.createElement("b"); b.textContent = m.label;
    d.append("decoded ", b, " \u2192 robot: " + m.action);
    if (app.grid) app.grid.last = m;
  }

  // ---------------------------------------------------------------- robot top view
  function plantState(m) {
    app.plant = m;
    if (typeof m.x === "number") { app.trail.push([m.x, m.y]); if (app.trail.length > 2000) app.trail.shift(); }
  }
  function drawTopView() {
    const cv = $("topview"), ctx = cv.getContext("2d"), room = app.room, p = app.plant;
    if (!p && !room) return;
    const w = room ? room.width : 6, h = room ? room.height : 4;
    const s = Math.min(cv.width / w, cv.height / h), X = (x) => x * s, Y = (y) => cv.height - y * s;
    ctx.fillStyle = "#111"; ctx.fillRect(0, 0, cv.width, cv.height);
    if (room) {
      ctx.strokeStyle = "#bbb"; ctx.lineWidth = Math.max(2, 2 * room.wall_radius * s);
      room.walls.forEach((wl) => { ctx.beginPath(); ctx.moveTo(X(wl[0][0]), Y(wl[0][1])); ctx.lineTo(X(wl[1][0]), Y(wl[1][1])); ctx.stroke(); });
      ctx.fillStyle = "#555";
      room.obstacles.forEach((poly) => { ctx.beginPath(); poly.forEach((v, i) => i ? ctx.lineTo(X(v[0]), Y(v[1])) : ctx.moveTo(X(v[0]), Y(v[1]))); ctx.closePath(); ctx.fill(); });
      const g = room.goal; ctx.strokeStyle = "#4caf50"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(X(g[0]), Y(g[1]), g[2] * s, 0, 2 * Math.PI); ctx.stroke();
      Object.keys(room.lights || {}).forEach((name) => {
        const l = room.lights[name], on = p && p.lights && p.lights[name];
        ctx.fillStyle = on ? "#ffeb3b" : "#555"; ctx.beginPath(); ctx.arc(X(l[0]), Y(l[1]), 8, 0, 2 * Math.PI); ctx.fill();
      });
    }
    if (app.trail.length > 1) {
      ctx.strokeStyle = "#2196f3"; ctx.lineWidth = 1.5; ctx.beginPath();
      app.trail.forEach((q, i) => i ? ctx.lineTo(X(q[0]), Y(q[1])) : ctx.moveTo(X(q[0]), Y(q[1]))); ctx.stroke();
    }
    if (p && typeof p.x === "number") {
      const r = (p.radius || 0.15) * s;
      ctx.fillStyle = p.walking === false ? "#ff9800" : "#2196f3";
      ctx.beginPath(); ctx.arc(X(p.x), Y(p.y), r, 0, 2 * Math.PI); ctx.fill();
      ctx.strokeStyle = "#fff"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(X(p.x), Y(p.y));
      ctx.lineTo(X(p.x + 1.6 * (p.radius || 0.15) * Math.cos(p.heading)), Y(p.y + 1.6 * (p.radius || 0.15) * Math.sin(p.heading))); ctx.stroke();
      $("robot-state").textContent = "robot: x " + p.x.toFixed(2) + " m, y " + p.y.toFixed(2) + " m, heading " +
        (p.heading * 180 / Math.PI).toFixed(0) + "\u00b0, " + (p.walking === false ? "stopped" : "walking") +
        (p.avoiding ? ", avoiding" : "") + (p.at_goal ? ", at the goal" : "");
    }
  }

  // ---------------------------------------------------------------- robot arm
  // Two views of the arm's stick figure in the torso frame (front: y, z; side: x, z),
  // the hand's path over the gesture faded behind it, the gesture's name and progress.
  function drawArmView() {
    const cv = $("armview"), arm = app.plant && app.plant.arm;
    if (!arm || !arm.front || arm.front.length < 2) { cv.classList.add("hidden"); $("arm-state").textContent = ""; return; }
    cv.classList.remove("hidden");
    const ctx = cv.getContext("2d"), half = cv.width / 2, span = 0.5;  // metres per panel height
    ctx.fillStyle = "#111"; ctx.fillRect(0, 0, cv.width, cv.height);
    const panel = (pts, path, x0, at, title) => {  // at: where the torso is, of the width
      const s = cv.height / span, ox = x0 + half * at, oy = cv.height * 0.7;  // z: -0.15..0.35 m
      const X = (u) => ox + u * s, Y = (v) => oy - v * s;
      ctx.fillStyle = "#777"; ctx.font = "12px sans-serif"; ctx.fillText(title, x0 + 6, 14);
      if (path && path.length > 1) {
        ctx.strokeStyle = "#555"; ctx.lineWidth = 1; ctx.setLineDash([4, 3]); ctx.beginPath();
        path.forEach((q, i) => i ? ctx.lineTo(X(q[0]), Y(q[1])) : ctx.moveTo(X(q[0]), Y(q[1]))); ctx.stroke(); ctx.setLineDash([]);
      }
      ctx.strokeStyle = arm.gesture ? "#ff9800" : "#2196f3"; ctx.lineWidth = 4; ctx.beginPath();
      pts.forEach((q, i) => i ? ctx.lineTo(X(q[0]), Y(q[1])) : ctx.moveTo(X(q[0]), Y(q[1]))); ctx.stroke();
      ctx.fillStyle = "#fff";
      pts.forEach((q) => { ctx.beginPath(); ctx.arc(X(q[0]), Y(q[1]), 3, 0, 2 * Math.PI); ctx.fill(); });
    };
    // seen from the front the robot's left (+y) is on the viewer's right: drawn as it is
    panel(arm.front, arm.path_front, 0, 0.75, "arm, front");  // the right arm: to the left
    panel(arm.side, arm.path_side, half, 0.3, "arm, side (forward \u2192)");
    ctx.strokeStyle = "#333"; ctx.beginPath(); ctx.moveTo(half, 0); ctx.lineTo(half, cv.height); ctx.stroke();
    $("arm-state").textContent = arm.gesture
      ? "arm: gesture " + arm.gesture + " " + Math.round(100 * (arm.progress || 0)) + " %"
      : "arm: " + (arm.last ? "still, after " + arm.last : "at rest");
  }

  // ---------------------------------------------------------------- frame loop
  let last = null, measured = [], drawEvery = 0;
  function frame(t) {
    requestAnimationFrame(frame);
    if (last !== null) {
      const dt = t - last;
      if (app.refreshMeasured === null) {
        measured.push(dt);
        if (measured.length >= MEASURE_FRAMES) {
          const sorted = measured.slice().sort((a, b) => a - b);
          app.refreshMeasured = 1000 / sorted[Math.floor(sorted.length / 2)];
          connect();
        }
      } else {
        const period = 1000 / (app.refreshRate || app.refreshMeasured);
        app.stats.frames += 1; app.stats.intervals.push(dt);
        if (app.stats.intervals.length > LOG_SIZE) app.stats.intervals.shift();
        if (dt > 1.5 * period) app.stats.dropped += Math.round(dt / period) - 1;
        else if (dt < 0.5 * period) app.stats.doubled += 1;
      }
    }
    last = t;
    if (pendingAcks.length) {                 // the frame that shows the last update(s)
      const painted = performance.now();
      pendingAcks.forEach((a) => send({ type: "ack", seq: a.seq, applied: a.applied, painted: painted, frame_time: t }));
      app.updates.forEach((u) => { if (u.painted === undefined) u.painted = painted; });
      pendingAcks = [];
    }
    if (app.paradigm === "ssvep") ssvepFrame(t);
    else if (app.paradigm === "p300") p300Frame(t);
    if (++drawEvery % 2 === 0) { drawTopView(); drawArmView(); }  // 30 Hz is enough
  }
  requestAnimationFrame(frame);

  setInterval(() => {
    const s = app.stats;
    send({ type: "stats", stats: { frames: s.frames, dropped: s.dropped, doubled: s.doubled,
                                   refresh_measured: app.refreshMeasured } });
  }, 1000);

  function status() {
    const s = app.stats;
    $("status").textContent = (app.connected ? "connected" : "disconnected") + " \u00b7 " + (app.role || "-") +
      " \u00b7 measured " + (app.refreshMeasured ? app.refreshMeasured.toFixed(2) : "?") + " Hz, stimuli for " +
      (app.refreshRate || "?") + " Hz \u00b7 frames " + s.frames + ", dropped " + s.dropped + ", doubled " + s.doubled;
  }
  setInterval(status, 500);

  // the controlling tab's focus: a session stops the robot while nobody sees the page
  let focusNow = { focused: true, visible: true };
  function focusSend(change) {
    focusNow = Object.assign({}, focusNow, change);
    send({ type: "focus", focused: focusNow.focused, visible: focusNow.visible });
  }
  window.addEventListener("blur", () => focusSend({ focused: false }));
  window.addEventListener("focus", () => focusSend({ focused: true }));
  document.addEventListener("visibilitychange", () => focusSend({ visible: document.visibilityState === "visible" }));

  document.addEventListener("keydown", (ev) => {
    if (ev.ctrlKey || ev.altKey || ev.metaKey) return;
    if (["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight", " ", "Enter"].indexOf(ev.key) >= 0) ev.preventDefault();
    if (app.role === "controller") send({ type: "key", key: ev.key });
  });
})();
