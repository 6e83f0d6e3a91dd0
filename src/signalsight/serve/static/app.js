// signalsight operator dashboard: plain JavaScript, no build step, no external resources.
// Reads the JSON API under /api/v1/ (live updates from the server-sent event stream, polling
// when the stream fails) and the annotated camera JPEGs.
"use strict";

(function () {
  const API = "/api/v1";
  const CAMERA_REFRESH_MS = 400;
  const TIMELINE_REFRESH_MS = 2000;
  const TIMELINE_CYCLES = 3;
  const POLL_STATE_MS = 1000;
  const POLL_EVENTS_MS = 2000;
  const COUNTS_REFRESH_MS = 10000;
  const STREAM_RETRY_MS = 10000;
  const MAX_EVENTS = 30;
  const MAX_EXTRAPOLATE_S = 1.5; // wall seconds the clock runs on between two states

  const COLORS = { green: "#1f9d55", amber: "#e8a400", all_red: "#d33a2c", red: "#d33a2c" };

  const S = {
    state: null,
    stateAt: 0, // performance.now() when the state arrived
    stream: null,
    polling: false,
    pollTimers: [],
    lastInterval: null,
    current: null,
    events: new Map(), // seq -> event
    lastSeq: null,
    cameraNames: "",
    cams: {}, // name -> {img, status, busy, frame, url, counter}
    laneNames: "",
    laneRows: {}, // lane -> {cells}
    planKey: "",
    stagesKey: "",
    timeline: null,
  };

  const $ = (id) => document.getElementById(id);
  const el = (tag, cls, text) => {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined && text !== null) e.textContent = text;
    return e;
  };

  function fmtClock(t) {
    if (typeof t !== "number" || !isFinite(t)) return "–";
    const neg = t < 0;
    let s = Math.floor(Math.abs(t));
    const h = Math.floor(s / 3600);
    s -= h * 3600;
    const m = Math.floor(s / 60);
    s -= m * 60;
    const mm = String(m).padStart(2, "0");
    const ss = String(s).padStart(2, "0");
    return (neg ? "-" : "") + (h ? h + ":" + mm : mm) + ":" + ss;
  }

  function fmtNum(v, digits) {
    if (typeof v !== "number" || !isFinite(v)) return "–";
    return v.toFixed(digits);
  }

  // Beyond loopback every read needs a token: asked once, kept in a same-site cookie that
  // fetch and EventSource send with every request (an EventSource cannot send a header).
  let asked = false;
  function askToken() {
    if (asked) return;
    asked = true;
    const t = window.prompt("This junction needs a read token (ask its operator):");
    if (!t) return;
    const secure = location.protocol === "https:" ? "; Secure" : "";
    document.cookie =
      "signalsight_token=" + encodeURIComponent(t.trim()) + "; path=/; SameSite=Strict" + secure;
    location.reload();
  }

  function fetchJSON(path) {
    return fetch(API + path, { cache: "no-store" }).then((r) => {
      if (r.status === 401) askToken();
      if (!r.ok) throw new Error(path + ": HTTP " + r.status);
      return r.json();
    });
  }

  function setLink(mode) {
    const b = $("link");
    b.textContent = mode;
    b.className = "badge " + (mode === "live" ? "badge-live" : "badge-off");
  }

  // ---------------------------------------------------------------- state

  function onState(st) {
    if (!st || typeof st !== "object") return;
    S.state = st;
    S.stateAt = performance.now();
    if (st.interval && typeof st.interval === "object") S.current = st.interval;
    renderHeader(st);
    renderSignal(st);
    renderCameraFrames(st);
    renderLanes();
    tick();
  }

  // Time since the state arrived, in control seconds, so the clock and the interval's elapsed
  // time run smoothly between states (at most MAX_EXTRAPOLATE_S wall seconds on).
  function extrapolated() {
    const st = S.state;
    const speed = typeof st.speed === "number" && st.speed > 0 ? st.speed : 0;
    const wall = Math.min((performance.now() - S.stateAt) / 1000, MAX_EXTRAPOLATE_S);
    return wall * speed;
  }

  function tick() {
    const st = S.state;
    if (!st) return;
    const dt = extrapolated();
    $("sim-time").textContent = fmtClock((st.t_s || 0) + dt);
    const sig = st.signal || {};
    const stage = $("stage");
    const interval = sig.interval || "";
    const parts = ["stage " + (sig.stage !== undefined ? sig.stage : "–")];
    if (interval) parts.push(interval.replace("_", " "));
    if (typeof sig.elapsed_s === "number") parts.push(fmtNum(sig.elapsed_s + dt, 1) + " s");
    const text = parts.join(" · ");
    if (stage.textContent !== text) stage.textContent = text;
    stage.className = "stage " + interval;
    stage.dataset.stage = sig.stage !== undefined ? String(sig.stage) : "";
    stage.dataset.interval = interval;
  }

  function renderHeader(st) {
    const j = st.junction || {};
    const title = "signalsight" + (j.name ? " — " + j.name : "");
    if ($("title").textContent !== title) {
      $("title").textContent = title;
      document.title = title;
    }
    $("mode").textContent = st.mode || "–";
    $("speed").textContent = typeof st.speed === "number" ? st.speed + "×" : "–";
    const c = st.controller || {};
    $("controller").textContent =
      (c.name || "–") + (c.kind && c.kind !== c.name ? " (" + c.kind + ")" : "");
    $("fallback").hidden = !st.fallback;
    const behind = typeof st.behind_s === "number" ? st.behind_s : 0;
    $("behind").hidden = !(behind > 2);
    $("behind").textContent = "behind " + fmtNum(behind, 0) + " s";
    $("behind").title = "control time runs this far behind the wall clock × speed";
    $("finished").hidden = !st.finished;
    $("error").hidden = !st.error;
    $("error").title = st.error ? String(st.error) : "";
    const w = $("writes");
    w.textContent = st.writes_enabled ? "writes on" : "read-only";
    w.className = "badge " + (st.writes_enabled ? "badge-on" : "badge-off");
  }

  function headClass(ch) {
    if (ch === "G" || ch === "g") return "g";
    if (ch === "y" || ch === "Y" || ch === "u") return "y";
    if (ch === "r" || ch === "R" || ch === "s") return "r";
    return "o";
  }

  function renderSignal(st) {
    const sig = st.signal || {};
    const links = typeof sig.links === "string" ? sig.links : "";
    const box = $("links");
    if (box.dataset.links !== links) {
      box.dataset.links = links;
      box.replaceChildren();
      for (let i = 0; i < links.length; i++) {
        const h = el("span", "head " + headClass(links[i]));
        h.title = "link " + i + ": " + links[i];
        box.appendChild(h);
      }
    }
    const stages = (st.junction && st.junction.stages) || [];
    const plan = st.plan || {};
    const cur = Array.isArray(plan.current_greens_s) ? plan.current_greens_s : null;
    const nxt = Array.isArray(plan.next_greens_s) ? plan.next_greens_s : null;
    const n = Math.max(stages.length, cur ? cur.length : 0, nxt ? nxt.length : 0);
    const key = JSON.stringify([n, cur, nxt, sig.stage]);
    if (key !== S.planKey) {
      S.planKey = key;
      const head = $("plan-head");
      const rowCur = $("plan-current");
      const rowNext = $("plan-next");
      head.replaceChildren(el("th", null, "green (s)"));
      rowCur.replaceChildren(el("th", null, "current"));
      rowNext.replaceChildren(el("th", null, "next"));
      for (let i = 0; i < n; i++) {
        const idx = stages[i] && stages[i].index !== undefined ? stages[i].index : i;
        const th = el("th", null, "stage " + idx);
        if (stages[i] && stages[i].green) th.title = stages[i].green;
        head.appendChild(th);
        const now = idx === sig.stage ? "now" : "";
        rowCur.appendChild(el("td", now, cur && i < cur.length ? fmtNum(cur[i], 1) : "–"));
        rowNext.appendChild(el("td", null, nxt && i < nxt.length ? fmtNum(nxt[i], 1) : "–"));
      }
    }
    const src = [];
    if (plan.source) src.push("plan: " + plan.source);
    if (typeof sig.next_stage === "number") src.push("next stage " + sig.next_stage);
    $("plan-source").textContent = src.join(" · ");
    const g = st.guard;
    const guardBox = $("guard");
    guardBox.replaceChildren();
    if (g && typeof g === "object") {
      guardBox.appendChild(document.createTextNode("guard: "));
      const r = el("span", g.refusals ? "alert" : null, (g.refusals || 0) + " refusals");
      const f = el("span", g.faults ? "alert" : null, (g.faults || 0) + " faults");
      guardBox.appendChild(r);
      guardBox.appendChild(document.createTextNode(" · "));
      guardBox.appendChild(f);
    }
  }

  // -------------------------------------------------------------- cameras

  function cameraList(st) {
    if (Array.isArray(st.cameras)) return st.cameras.map(String);
    const h = st.health && st.health.cameras;
    return h ? Object.keys(h) : [];
  }

  function buildCameras(names) {
    const box = $("cameras");
    for (const name of Object.keys(S.cams)) {
      const c = S.cams[name];
      if (c.url) URL.revokeObjectURL(c.url);
    }
    S.cams = {};
    box.replaceChildren();
    for (const name of names) {
      const fig = el("figure");
      const img = el("img", "camera");
      img.dataset.camera = name;
      img.dataset.frame = "";
      img.alt = "camera " + name;
      const cap = el("figcaption");
      cap.appendChild(el("span", "name", name));
      const status = el("span", "muted", "waiting");
      cap.appendChild(status);
      fig.appendChild(img);
      fig.appendChild(cap);
      box.appendChild(fig);
      S.cams[name] = { img, status, busy: false, frame: null, url: null, counter: 0 };
    }
  }

  function renderCameraFrames(st) {
    const names = cameraList(st);
    const key = names.join("\n");
    if (key !== S.cameraNames) {
      S.cameraNames = key;
      buildCameras(names);
    }
    const health = (st.health && st.health.cameras) || {};
    for (const name of names) {
      const c = S.cams[name];
      const h = health[name];
      if (!c || !h) continue;
      let text;
      let cls;
      if (h.ok) {
        text = "ok";
        if (typeof h.frames === "number") text += " · " + h.frames + " frames";
        if (typeof h.last_frame_s === "number" && typeof st.t_s === "number") {
          const age = st.t_s - h.last_frame_s;
          if (age > 2) text += " · " + fmtNum(age, 0) + " s old";
        }
        cls = "cam-ok";
      } else {
        text = "error" + (h.error ? ": " + h.error : "");
        cls = "cam-bad";
      }
      c.status.textContent = text;
      c.status.className = cls;
    }
  }

  // Fetch the newest JPEG of each camera, decode it off-screen and only then swap it in, so the
  // picture never flickers; a camera whose frame number has not moved is not redrawn.
  function refreshCamera(name) {
    const c = S.cams[name];
    if (!c || c.busy) return;
    c.busy = true;
    c.counter += 1;
    const path = API + "/cameras/" + encodeURIComponent(name) + ".jpg?f=" + c.counter;
    let frame = null;
    fetch(path, { cache: "no-store" })
      .then((r) => {
        if (!r.ok) throw new Error("HTTP " + r.status);
        const h = r.headers.get("X-Frame-Index");
        frame = h !== null ? h : String(c.counter);
        if (frame === c.frame && c.url) return null;
        return r.blob();
      })
      .then((blob) => {
        if (!blob) {
          c.busy = false;
          return;
        }
        const url = URL.createObjectURL(blob);
        const pre = new Image();
        pre.onload = () => {
          if (S.cams[name] !== c) {
            URL.revokeObjectURL(url);
            return;
          }
          const old = c.url;
          c.img.src = url;
          c.url = url;
          c.frame = frame;
          c.img.dataset.frame = frame;
          if (old) URL.revokeObjectURL(old);
          c.busy = false;
        };
        pre.onerror = () => {
          URL.revokeObjectURL(url);
          c.busy = false;
        };
        pre.src = url;
      })
      .catch(() => {
        c.busy = false;
      });
  }

  function refreshCameras() {
    if (document.hidden) return;
    for (const name of Object.keys(S.cams)) refreshCamera(name);
  }

  // ---------------------------------------------------------------- lanes

  function renderLanes() {
    const st = S.state;
    if (!st) return;
    let lanes = (st.junction && st.junction.lanes) || [];
    if (!lanes.length) lanes = Object.keys(st.queues_veh || st.counts_since_start || {});
    const key = lanes.join("\n");
    const body = $("lanes").tBodies[0];
    if (key !== S.laneNames) {
      S.laneNames = key;
      S.laneRows = {};
      body.replaceChildren();
      for (const lane of lanes) {
        const tr = el("tr");
        tr.dataset.lane = lane;
        const cells = {
          lane: el("td", null, lane),
          total: el("td", "num"),
          now: el("td", "num"),
          last: el("td", "num"),
          flow: el("td", "num"),
          queue: el("td", "num"),
          health: el("td"),
        };
        for (const k of ["lane", "total", "now", "last", "flow", "queue", "health"]) {
          tr.appendChild(cells[k]);
        }
        body.appendChild(tr);
        S.laneRows[lane] = cells;
      }
    }
    const total = st.counts_since_start || {};
    const queues = st.queues_veh || {};
    const health = (st.health && st.health.lanes) || {};
    const iv = S.lastInterval;
    for (const lane of lanes) {
      const c = S.laneRows[lane];
      c.total.textContent = total[lane] !== undefined ? total[lane] : "–";
      const cur = S.current && S.current.counts ? S.current.counts[lane] : undefined;
      c.now.textContent = cur !== undefined ? cur : "–";
      c.last.textContent = iv && iv.counts && iv.counts[lane] !== undefined ? iv.counts[lane] : "–";
      const flow = iv && iv.flows_veh_h ? iv.flows_veh_h[lane] : undefined;
      c.flow.textContent = typeof flow === "number" ? fmtNum(flow, 0) : "–";
      c.queue.textContent = queues[lane] !== undefined ? queues[lane] : "–";
      const h = health[lane];
      if (!h) {
        c.health.textContent = "–";
        c.health.className = "";
      } else if (h.healthy) {
        c.health.textContent = "healthy";
        c.health.className = "healthy";
      } else {
        const faults = Array.isArray(h.faults) ? h.faults.join(", ") : "";
        c.health.textContent = faults || "faulty";
        c.health.className = "faulty";
      }
    }
    const info = [];
    if (iv) {
      info.push(
        "last interval " + (iv.seq !== undefined ? "#" + iv.seq + " " : "") +
          fmtClock(iv.start_s) + "–" + fmtClock(iv.end_s),
      );
    } else {
      info.push("no complete interval yet");
    }
    if (S.current && S.current.counts) {
      let n = 0;
      for (const v of Object.values(S.current.counts)) if (typeof v === "number") n += v;
      info.push("current since " + fmtClock(S.current.start_s) + ": " + n + " veh");
    }
    $("interval-info").textContent = info.join(" · ");
  }

  function onInterval(iv) {
    if (!iv || typeof iv !== "object") return;
    if (!S.lastInterval || !(iv.seq < S.lastInterval.seq)) S.lastInterval = iv;
    if (S.current && typeof iv.end_s === "number") S.current = { start_s: iv.end_s, counts: {} };
    renderLanes();
    loadCounts();
  }

  function loadCounts() {
    return fetchJSON("/counts?limit=1")
      .then((d) => {
        const ivs = Array.isArray(d.intervals) ? d.intervals : [];
        if (ivs.length) S.lastInterval = ivs[ivs.length - 1];
        if (d.current) S.current = d.current;
        renderLanes();
      })
      .catch(() => {});
  }

  // --------------------------------------------------------------- events

  // Every event is one line: the fields worth reading, the bulky ones (windows, per-lane inputs)
  // left to the API.
  const EVENT_SKIP = new Set(["seq", "t_s", "kind", "wall_utc", "run_id"]);
  const EVENT_BARE = ["action", "mode", "source"]; // shown as the value alone, first
  const EVENT_ORDER = ["accepted", "lane", "camera", "road", "who", "name", "problem", "reason"];
  const PLAN_SKIP = new Set(["window_s", "counts", "flows_veh_h", "plan", "road", "mode", "note"]);

  function fmtValue(v) {
    if (v === null || v === undefined) return "–";
    if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toFixed(1);
    if (typeof v === "boolean") return v ? "yes" : "no";
    if (Array.isArray(v)) return v.map(fmtValue).join("/");
    if (typeof v === "object") {
      const inner = [];
      for (const [k, x] of Object.entries(v)) {
        if (x === null || typeof x !== "object" || Array.isArray(x)) inner.push(k + " " + fmtValue(x));
      }
      return inner.join(", ");
    }
    return String(v);
  }

  function isEmpty(v) {
    return v === null || v === undefined || v === "" || (Array.isArray(v) && !v.length);
  }

  function fieldText(k, v) {
    if (k === "accepted") return v ? "accepted" : "refused";
    if (k === "healthy") return v ? "healthy" : "unhealthy";
    if (typeof v === "boolean") return v ? k.replace(/_/g, " ") : null;
    if (k === "greens_s" && Array.isArray(v)) {
      return "greens " + v.map((g) => (typeof g === "number" ? fmtNum(g, 1) : fmtValue(g))).join("/") + " s";
    }
    return k.replace(/_/g, " ") + " " + fmtValue(v);
  }

  function planSummary(ev) {
    const parts = [];
    const p = ev.plan && typeof ev.plan === "object" ? ev.plan : {};
    if (!isEmpty(ev.road)) parts.push("road " + fmtValue(ev.road));
    if (Array.isArray(p.greens_s)) parts.push(fieldText("greens_s", p.greens_s));
    else parts.push("no plan");
    if (typeof p.cycle_s === "number") parts.push("cycle " + fmtNum(p.cycle_s, 1) + " s");
    for (const flag of ["oversaturated", "no_demand", "clamped"]) {
      if (p[flag]) parts.push(flag.replace("_", " "));
    }
    if (!isEmpty(ev.mode)) parts.push(String(ev.mode));
    if (Array.isArray(ev.flows_veh_h)) {
      parts.push("flows " + ev.flows_veh_h.map((q) => fmtNum(q, 0)).join("/") + " veh/h");
    }
    if (Array.isArray(ev.excluded_lanes) && ev.excluded_lanes.length) {
      parts.push("excluded " + ev.excluded_lanes.join(", "));
    }
    for (const [k, v] of Object.entries(ev)) {
      if (EVENT_SKIP.has(k) || PLAN_SKIP.has(k) || k === "excluded_lanes" || isEmpty(v)) continue;
      const t = fieldText(k, v);
      if (t) parts.push(t);
    }
    if (!isEmpty(ev.note)) parts.push(String(ev.note));
    return parts;
  }

  function summarize(ev) {
    let parts;
    if (ev.kind === "plan" && (ev.plan === null || typeof ev.plan === "object")) {
      parts = planSummary(ev);
    } else {
      parts = [];
      const done = new Set(EVENT_SKIP);
      for (const k of EVENT_BARE) {
        if (!isEmpty(ev[k])) parts.push(fmtValue(ev[k]));
        done.add(k);
      }
      const keys = EVENT_ORDER.filter((k) => k in ev).concat(Object.keys(ev));
      for (const k of keys) {
        if (done.has(k)) continue;
        done.add(k);
        if (isEmpty(ev[k])) continue;
        // "error · error boom" reads "error · boom"
        const t = parts.includes(k) ? fmtValue(ev[k]) : fieldText(k, ev[k]);
        if (t) parts.push(t);
      }
    }
    const s = parts.join(" · ");
    return s.length > 240 ? s.slice(0, 237) + "…" : s;
  }

  // refusals, faults, refused operator actions and service errors stand out
  function eventClass(ev) {
    const kind = String(ev.kind || "").replace(/[^a-z0-9_-]/gi, "");
    const alert =
      kind === "refusal" ||
      kind === "fault" ||
      ev.accepted === false ||
      (kind === "service" && ev.action === "error") ||
      (kind === "camera" && ev.ok === false) ||
      (kind === "sensor" && ev.healthy === false);
    return kind + (alert ? " alert" : "");
  }

  function addEvents(list) {
    let changed = false;
    for (const ev of list) {
      if (!ev || typeof ev.seq !== "number" || S.events.has(ev.seq)) continue;
      S.events.set(ev.seq, ev);
      if (S.lastSeq === null || ev.seq > S.lastSeq) S.lastSeq = ev.seq;
      changed = true;
    }
    if (!changed) return;
    const seqs = Array.from(S.events.keys()).sort((a, b) => b - a);
    for (const seq of seqs.slice(MAX_EVENTS)) S.events.delete(seq);
    renderEvents(seqs.slice(0, MAX_EVENTS));
  }

  function renderEvents(seqs) {
    const box = $("events");
    box.replaceChildren();
    for (const seq of seqs) {
      const ev = S.events.get(seq);
      const kind = String(ev.kind || "");
      const li = el("li", eventClass(ev));
      li.dataset.seq = String(seq);
      const t = el("span", "t", fmtClock(ev.t_s));
      if (ev.wall_utc) t.title = ev.wall_utc;
      li.appendChild(t);
      li.appendChild(el("span", "kind", kind));
      li.appendChild(el("span", "what", summarize(ev)));
      box.appendChild(li);
    }
    if (!seqs.length) box.appendChild(el("li", "empty", "no events yet"));
  }

  function loadEvents() {
    const q = S.lastSeq === null ? "/events?limit=" + MAX_EVENTS : "/events?after=" + S.lastSeq;
    return fetchJSON(q)
      .then((d) => {
        const list = Array.isArray(d.events) ? d.events : [];
        addEvents(list);
        if (!S.events.size) renderEvents([]);
      })
      .catch(() => {});
  }

  // ------------------------------------------------------------- timeline

  function loadTimeline() {
    if (document.hidden) return Promise.resolve();
    return fetchJSON("/timeline?cycles=" + TIMELINE_CYCLES)
      .then((d) => {
        S.timeline = d;
        drawTimeline();
      })
      .catch(() => {});
  }

  function tickStep(span, widthPx) {
    const steps = [1, 2, 5, 10, 15, 20, 30, 60, 120, 300, 600, 900, 1800, 3600];
    for (const s of steps) if ((s / span) * widthPx >= 70) return s;
    return steps[steps.length - 1];
  }

  function drawTimeline() {
    const canvas = $("timeline");
    const d = S.timeline;
    const tr = d && Array.isArray(d.transitions) ? d.transitions : [];
    const st = S.state;
    const stages = (st && st.junction && st.junction.stages) || [];
    let nStages = stages.length;
    for (const x of tr) if (typeof x.stage === "number") nStages = Math.max(nStages, x.stage + 1);
    const left = 62;
    const right = 8;
    const top = 4;
    const axis = 22;
    const rowH = 24;
    const dpr = window.devicePixelRatio || 1;
    const W = canvas.clientWidth || 600;
    const H = top + Math.max(nStages, 2) * rowH + axis;
    if (canvas.style.height !== H + "px") canvas.style.height = H + "px";
    if (canvas.width !== Math.round(W * dpr) || canvas.height !== Math.round(H * dpr)) {
      canvas.width = Math.round(W * dpr);
      canvas.height = Math.round(H * dpr);
    }
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, W, H);
    ctx.font = "12px system-ui, sans-serif";
    ctx.textBaseline = "middle";
    if (!tr.length || !nStages) {
      ctx.fillStyle = "#66707c";
      ctx.fillText("waiting for the signal's history…", 10, H / 2);
      return;
    }
    const plotW = W - left - right;
    const t0 = tr[0].t_s;
    const t1 = Math.max(typeof d.t_s === "number" ? d.t_s : t0, tr[tr.length - 1].t_s);
    const span = Math.max(t1 - t0, 1);
    const x = (t) => left + ((t - t0) / span) * plotW;
    const rowY = (s) => top + s * rowH;
    // rows
    for (let s = 0; s < nStages; s++) {
      ctx.fillStyle = s % 2 ? "#f4f6f8" : "#eaedf1";
      ctx.fillRect(left, rowY(s), plotW, rowH);
      ctx.fillStyle = "#1d2530";
      ctx.textAlign = "left";
      const idx = stages[s] && stages[s].index !== undefined ? stages[s].index : s;
      ctx.fillText("stage " + idx, 4, rowY(s) + rowH / 2);
    }
    // bars
    for (let i = 0; i < tr.length; i++) {
      const a = tr[i];
      const end = i + 1 < tr.length ? tr[i + 1].t_s : t1;
      if (typeof a.stage !== "number" || end <= a.t_s) continue;
      ctx.fillStyle = COLORS[a.interval] || "#9aa4b1";
      const xa = x(a.t_s);
      const w = Math.max(x(end) - xa, 1);
      ctx.fillRect(xa, rowY(a.stage) + 3, w, rowH - 6);
    }
    // time axis
    const yAxis = top + nStages * rowH;
    ctx.strokeStyle = "#9aa4b1";
    ctx.beginPath();
    ctx.moveTo(left, yAxis + 0.5);
    ctx.lineTo(left + plotW, yAxis + 0.5);
    ctx.stroke();
    const step = tickStep(span, plotW);
    ctx.fillStyle = "#66707c";
    ctx.textAlign = "center";
    for (let t = Math.ceil(t0 / step) * step; t <= t1 + 1e-9; t += step) {
      const xt = Math.round(x(t)) + 0.5;
      ctx.beginPath();
      ctx.moveTo(xt, yAxis);
      ctx.lineTo(xt, yAxis + 4);
      ctx.stroke();
      ctx.fillText(fmtClock(t), Math.min(Math.max(xt, left + 16), W - 20), yAxis + 13);
    }
    // now
    ctx.strokeStyle = "#1d2530";
    ctx.beginPath();
    ctx.moveTo(left + plotW - 0.5, top);
    ctx.lineTo(left + plotW - 0.5, yAxis);
    ctx.stroke();
  }

  // ------------------------------------------------------- stream / polls

  function startPolling() {
    if (S.polling) return;
    S.polling = true;
    const poll = () => fetchJSON("/state").then(onState).catch(() => setLink("offline"));
    poll();
    S.pollTimers.push(setInterval(poll, POLL_STATE_MS));
    S.pollTimers.push(setInterval(loadEvents, POLL_EVENTS_MS));
  }

  function stopPolling() {
    S.polling = false;
    for (const t of S.pollTimers) clearInterval(t);
    S.pollTimers = [];
  }

  function parse(e) {
    try {
      return JSON.parse(e.data);
    } catch (_) {
      return null;
    }
  }

  function openStream() {
    if (S.stream) return;
    if (!window.EventSource) {
      setLink("polling");
      startPolling();
      return;
    }
    const es = new EventSource(API + "/stream");
    S.stream = es;
    es.addEventListener("state", (e) => onState(parse(e)));
    es.addEventListener("interval", (e) => onInterval(parse(e)));
    es.addEventListener("event", (e) => {
      const ev = parse(e);
      if (ev) addEvents([ev]);
    });
    es.addEventListener("gap", () => {
      loadEvents(); // the stream dropped some: fetch what is stored
      loadCounts();
    });
    es.onopen = () => {
      stopPolling();
      setLink("live");
      loadEvents(); // what was missed while the stream was down
      loadCounts();
    };
    es.onerror = () => {
      es.close();
      if (S.stream === es) S.stream = null;
      setLink("polling");
      startPolling();
      setTimeout(openStream, STREAM_RETRY_MS);
    };
  }

  function start() {
    renderEvents([]);
    fetchJSON("/state")
      .then(onState)
      .catch(() => setLink("offline"));
    loadEvents();
    loadCounts();
    loadTimeline();
    openStream();
    setInterval(tick, 100);
    setInterval(refreshCameras, CAMERA_REFRESH_MS);
    setInterval(loadTimeline, TIMELINE_REFRESH_MS);
    setInterval(loadCounts, COUNTS_REFRESH_MS);
    window.addEventListener("resize", drawTimeline);
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
