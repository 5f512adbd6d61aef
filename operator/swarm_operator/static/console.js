// clickswarm web console: draws the arena from above and turns clicks and keys
// into actions for the server, which puts them on the bus as Commands.
"use strict";

(() => {
  const COLOURS = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf",
                   "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22"];
  const MARGIN_PX = 16;
  const canvas = document.getElementById("arena");
  const ctx = canvas.getContext("2d");
  const game = { hello: null, poses: {}, states: {}, paths: {}, visited: new Set(),
                 collisions: 0, tick: null, t_s: 0, selected: null, sent: [], study: null };
  let socket = null;
  let dirty = true;

  // arena metres (x right, y up) <-> canvas pixels
  function scale() {
    const a = game.hello.arena;
    return Math.min((canvas.width - 2 * MARGIN_PX) / a.width_m,
                    (canvas.height - 2 * MARGIN_PX) / a.height_m);
  }
  function toPx(x, y) {
    return [MARGIN_PX + x * scale(), canvas.height - MARGIN_PX - y * scale()];
  }
  function toM(px, py) {
    return [(px - MARGIN_PX) / scale(), (canvas.height - MARGIN_PX - py) / scale()];
  }
  function robotIds() {
    const ids = game.hello ? [...game.hello.robots] : [];
    for (const id of Object.keys(game.poses).sort()) if (!ids.includes(id)) ids.push(id);
    return ids;
  }
  function colour(id) { return COLOURS[robotIds().indexOf(id) % COLOURS.length]; }
  function mode(id) { return game.states[id] ? game.states[id].mode : "unknown"; }

  function send(action) {
    action.view_t_s = game.t_s;
    if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(action));
    else notice("not connected to the console server");
  }
  function notice(text) { document.getElementById("notice").textContent = text; }
  function logLine(text) {
    const li = document.createElement("li");
    li.textContent = text;
    const log = document.getElementById("log");
    log.prepend(li);
    while (log.children.length > 50) log.lastChild.remove();
  }

  function fleetOp() {
    const ids = robotIds().filter((id) => game.states[id] && mode(id) !== "done");
    const anyMoving = ids.some((id) => mode(id) !== "paused");
    return anyMoving || ids.length === 0 ? "pause" : "resume";
  }

  function robotAt(px, py) {
    const reach = Math.max(game.hello.robot_radius_m * scale() * 1.6, 14);
    let best = null;
    let bestD = reach;
    for (const [id, p] of Object.entries(game.poses)) {
      const [rx, ry] = toPx(p.x_m, p.y_m);
      const d = Math.hypot(px - rx, py - ry);
      if (d <= bestD) { best = id; bestD = d; }
    }
    return best;
  }

  canvas.addEventListener("click", (e) => {
    if (!game.hello) return;
    const r = canvas.getBoundingClientRect();
    const px = (e.clientX - r.left) * canvas.width / r.width;
    const py = (e.clientY - r.top) * canvas.height / r.height;
    const id = robotAt(px, py);
    canvas.focus();
    if (id) { game.selected = id; send({ type: "click", robot: id }); dirty = true; }
  });

  document.getElementById("start").addEventListener("click", (e) => {
    e.currentTarget.hidden = true;
    send({ type: "start" });
  });

  // a study: the player's name, game k of N, and a start button for each game
  function showStudy() {
    const s = game.study;
    document.getElementById("study").hidden = !s;
    if (!s) return;
    document.getElementById("player").textContent = `player ${s.player}`;
    // between games the page still shows the last one (the header names its config):
    // the game the study waits to start is the next one
    const next = game.over && ["ready", "queued", "starting"].includes(s.state);
    document.getElementById("gameno").textContent = (next ? "next: " : "") +
      `game ${s.game} of ${s.games}` + (s.config ? ` (config ${s.config})` : "");
    const text = { ready: "Press start when you are ready.", starting: "starting the game…",
                   queued: `waiting for a free game: place ${s.place} in the queue`,
                   playing: "playing", mining: "mining your games…",
                   training: "training your tree on your games so far…",
                   done: s.report ? `done; report: ${s.report}` : "done" }[s.state] || s.state;
    document.getElementById("studytext").textContent = (s.last ? `${s.last}. ` : "") + text;
    const start = document.getElementById("start");
    start.hidden = s.state !== "ready";
    start.textContent = `Start game ${s.game} of ${s.games}`;
    showAssist(s);
  }

  // an assisted study: which policy (which round's tree) the robots run, and the rounds
  function showAssist(s) {
    const box = document.getElementById("assist");
    box.hidden = !s.assist;
    if (!s.assist) return;
    document.getElementById("assisttext").textContent = s.assist.text;
    const rounds = s.rounds || [];
    const table = document.getElementById("rounds");
    table.hidden = rounds.length === 0;
    const num = (v, digits) => (v === null || v === undefined ? "-" : v.toFixed(digits));
    table.querySelector("tbody").replaceChildren(...rounds.map((r) => {
      const tr = document.createElement("tr");
      // the tree of round k as "tree k"; another policy by its name
      const tree = /^mined:round-(\d+)\//.exec(r.policy);
      for (const text of [r.round, tree ? `tree ${tree[1]}` : r.policy,
                          num(r.interventions_per_min, 2),
                          num(r.mission_time_s, 1), num(r.pause_time_s, 1), r.collisions,
                          r.agreement_pct === null ? "-" : `${r.agreement_pct.toFixed(1)} %`]) {
        const td = document.createElement("td");
        td.textContent = String(text);
        tr.append(td);
      }
      return tr;
    }));
  }

  document.getElementById("fleet").addEventListener("click", (e) => {
    e.currentTarget.blur();
    send({ type: "fleet", op: fleetOp() });
  });

  document.addEventListener("keydown", (e) => {
    if (!game.hello || e.ctrlKey || e.metaKey || e.altKey) return;
    const key = e.key.toLowerCase();
    if (e.key === " " || e.code === "Space") {
      e.preventDefault();
      send({ type: "fleet", op: fleetOp() });
    } else if (/^Digit[1-9]$/.test(e.code)) {
      const id = robotIds()[Number(e.code.slice(5)) - 1];
      if (id) { game.selected = id; dirty = true; notice(`selected ${id}`); }
    } else if (policyByKey(key)) {
      if (policyByKey(key).name === "mined" && !game.hello.mined) {
        notice("no mined policy: start the console with --mined FILE");
        return;
      }
      if (e.shiftKey) send({ type: "policy", key, robot: "" });
      else if (game.selected) send({ type: "policy", key, robot: game.selected });
      else notice("select a robot first (1-9), or use shift for every robot");
    }
  });

  // the policies the keys set, and their help, as the server's registry has them
  function policyByKey(key) {
    return game.hello.policies.find((p) => p.key === key);
  }
  function showPolicies() {
    document.getElementById("policies").replaceChildren(...game.hello.policies.map((p) => {
      const li = document.createElement("li");
      const kbd = document.createElement("kbd");
      kbd.textContent = p.key;
      li.append(kbd, ` ${p.name}: ${p.help}`);
      return li;
    }));
  }

  function onMessage(msg) {
    if (msg.type === "hello") {  // a new game (a study's next one) starts the page over
      Object.assign(game, { hello: msg, poses: {}, states: {}, paths: {}, visited: new Set(),
                            collisions: 0, tick: null, t_s: 0, selected: null, over: false,
                            study: msg.study });
      document.getElementById("config").textContent = `config ${msg.config}`;
      document.getElementById("log").replaceChildren();
      document.getElementById("clickhelp").textContent = msg.corrections
        ? "Click a robot to correct the robots' policy: a robot it lets go, to pause it; " +
          "one it holds (or you paused), to let it go."
        : "Click a robot to pause it; click it again to resume it.";
      showPolicies();
      showStudy();
      fit();
    } else if (msg.type === "study") {
      game.study = msg.study;
      showStudy();
    } else if (msg.type === "update") {
      Object.assign(game.poses, msg.poses);
      Object.assign(game.states, msg.states);
      Object.assign(game.paths, msg.paths);
      game.visited = new Set(msg.visited);
      game.collisions = msg.collisions;
      game.tick = msg.tick;
      game.t_s = msg.t_s;
      for (const ev of msg.events) {
        if (ev.kind !== "goal_reached") logLine(`${ev.t_s.toFixed(1)} s ${ev.kind} ${ev.robots.join(" ")}`);
        if (ev.kind === "game_end") { game.over = true; showStudy(); }
      }
    } else if (msg.type === "sent") {
      const c = msg.command;
      game.sent.push(msg);
      const why = c.intervention ? ` (a correction: the policy said ${c.policy_said})` : "";
      logLine(`${c.t_s.toFixed(1)} s you: ${c.op} ${c.robot || "all"} ${c.policy}${why}`);
      notice("");
    } else if (msg.type === "notice") {
      notice(msg.text);
    }
    dirty = true;
  }

  function connect() {
    // the page's own query goes along: a served player's token
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    socket = new WebSocket(`${scheme}://${location.host}/ws${location.search}`);
    socket.onmessage = (e) => onMessage(JSON.parse(e.data));
    socket.onclose = () => {
      const finished = game.study ? game.study.state === "done" : game.over;
      notice(finished ? (game.study ? "study complete" : "game over")
                      : "connection lost; retrying…");
      if (!finished) setTimeout(connect, 1000);
    };
    socket.onopen = () => notice("");
  }

  function fit() {
    const a = game.hello.arena;
    let w = Math.max(480, Math.min(window.innerWidth - 420, 1200));
    // a tall arena (make-game --rooms 2x8) fits the window's height as well
    const high = Math.max(320, window.innerHeight - 24);
    w = Math.min(w, (high - 2 * MARGIN_PX) * a.width_m / a.height_m + 2 * MARGIN_PX);
    canvas.width = Math.round(w);
    canvas.height = Math.round((w - 2 * MARGIN_PX) * a.height_m / a.width_m + 2 * MARGIN_PX);
    dirty = true;
  }
  window.addEventListener("resize", () => { if (game.hello) fit(); });

  function drawArena() {
    const a = game.hello.arena;
    const s = scale();
    game.hello.arena.rooms.forEach((r, i) => {
      const [x0, y1] = toPx(r[0], r[3]);
      ctx.fillStyle = i % 2 ? "#ece7dc" : "#f4f1ea";
      ctx.fillRect(x0, y1, (r[2] - r[0]) * s, (r[3] - r[1]) * s);
      ctx.fillStyle = "#b8b0a0";
      ctx.font = "12px system-ui";
      ctx.fillText(`room ${i + 1}`, x0 + 6, y1 + 16);
    });
    ctx.strokeStyle = "#444";
    ctx.lineCap = "square";
    ctx.lineWidth = Math.max(2, a.wall_thickness_m * s);
    for (const w of a.walls) {
      ctx.beginPath();
      ctx.moveTo(...toPx(w[0], w[1]));
      ctx.lineTo(...toPx(w[2], w[3]));
      ctx.stroke();
    }
  }

  function drawPoints() {
    for (const p of game.hello.points) {
      const [x, y] = toPx(p.x_m, p.y_m);
      const seen = game.visited.has(p.id);
      ctx.strokeStyle = seen ? "#7a9a7a" : "#d01010";
      ctx.lineWidth = 3;
      ctx.beginPath();
      ctx.moveTo(x - 7, y - 7); ctx.lineTo(x + 7, y + 7);
      ctx.moveTo(x + 7, y - 7); ctx.lineTo(x - 7, y + 7);
      ctx.stroke();
      ctx.fillStyle = seen ? "#7a9a7a" : "#a00";
      ctx.font = "11px system-ui";
      ctx.fillText(p.id, x + 9, y - 6);
    }
  }

  function drawRobot(id) {
    const p = game.poses[id];
    const col = colour(id);
    const path = game.paths[id];
    const [x, y] = toPx(p.x_m, p.y_m);
    if (path && path.length && mode(id) !== "done") {
      ctx.strokeStyle = col;
      ctx.globalAlpha = 0.55;
      ctx.setLineDash([6, 5]);
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.moveTo(x, y);
      for (const [wx, wy] of path) ctx.lineTo(...toPx(wx, wy));
      ctx.stroke();
      ctx.setLineDash([]);
      ctx.globalAlpha = 1;
    }
    const r = Math.max(game.hello.robot_radius_m * scale(), 6);
    const paused = mode(id) === "paused";
    ctx.fillStyle = col;
    ctx.beginPath();
    ctx.arc(x, y, r, 0, 2 * Math.PI);
    ctx.fill();
    ctx.strokeStyle = id === game.selected ? "#000" : "#fff";
    ctx.lineWidth = id === game.selected ? 3 : 1.5;
    ctx.stroke();
    ctx.strokeStyle = "#fff";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(x, y);
    ctx.lineTo(x + Math.cos(p.yaw_rad) * r, y - Math.sin(p.yaw_rad) * r);
    ctx.stroke();
    if (paused) {
      ctx.strokeStyle = "#ff8c00";
      ctx.lineWidth = 3;
      ctx.beginPath();
      ctx.arc(x, y, r + 5, 0, 2 * Math.PI);
      ctx.stroke();
      ctx.fillStyle = "#ff8c00";
      ctx.fillRect(x + r + 6, y - r - 12, 3, 10);
      ctx.fillRect(x + r + 11, y - r - 12, 3, 10);
    }
    ctx.fillStyle = "#111";
    ctx.font = "bold 12px system-ui";
    ctx.fillText(id, x - r, y + r + 14);
  }

  function drawPanel() {
    const body = document.querySelector("#robots tbody");
    body.replaceChildren(...robotIds().map((id) => {
      const s = game.states[id];
      const tr = document.createElement("tr");
      if (id === game.selected) tr.className = "selected";
      const cells = [id, s ? s.mode + (s.paused_by ? ` (${s.paused_by})` : "") : "-",
                     s ? s.policy : "-", s ? s.goal : "-",
                     s ? s.pause_time_s.toFixed(1) : "-"];
      cells.forEach((text, i) => {
        const td = document.createElement("td");
        if (i === 0) {
          const sw = document.createElement("span");
          sw.className = "swatch";
          sw.style.background = colour(id);
          td.append(sw);
        }
        if (i === 1 && s) td.className = s.mode;
        td.append(text);
        tr.append(td);
      });
      return tr;
    }));
    const t = game.tick ? `t = ${game.tick.t_s.toFixed(1)} s (tick ${game.tick.seq}, ${game.tick.mode})`
                        : `t = ${game.t_s.toFixed(1)} s`;
    document.getElementById("clock").textContent = t;
    const total = game.hello.points.length;
    const seen = game.hello.points.filter((p) => game.visited.has(p.id)).length;
    document.getElementById("totals").textContent =
      `collisions: ${game.collisions} · points visited: ${seen}/${total}`;
    const button = document.getElementById("fleet");
    const op = fleetOp();
    button.textContent = op === "pause" ? "Pause all (space)" : "Resume all (space)";
    button.className = op;
  }

  function frame() {
    if (dirty && game.hello) {
      dirty = false;
      ctx.clearRect(0, 0, canvas.width, canvas.height);
      drawArena();
      drawPoints();
      for (const id of robotIds()) if (game.poses[id]) drawRobot(id);
      drawPanel();
    }
    requestAnimationFrame(frame);
  }

  // For tests and scripts: where a robot is drawn, in page (client) coordinates.
  window.clickswarm = {
    game,
    ready: () => game.hello !== null && Object.keys(game.poses).length > 0,
    study: () => game.study,
    robotIds,
    robotClientXY(id) {
      const p = game.poses[id];
      if (!p) return null;
      const [px, py] = toPx(p.x_m, p.y_m);
      const r = canvas.getBoundingClientRect();
      return { x: r.left + px * r.width / canvas.width, y: r.top + py * r.height / canvas.height };
    },
    toM,
  };

  connect();
  requestAnimationFrame(frame);
})();
