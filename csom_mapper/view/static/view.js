// csom view: draws the live map sent by csom_mapper/view/server.py over a WebSocket, in SVG.
// Plain script, no library: the page must work with no internet and stay small to read.
// Map frame metres go straight into SVG user units; the y axis is flipped once (#world).
'use strict';

const SVG_NS = 'http://www.w3.org/2000/svg'; // a namespace name, never fetched
const COMMANDS = ['confirm', 'discard', 'reset'];
const view = {
  map: null, truth: null, pose: null, trail: [], selected: null, box: null, userBox: false,
  team: new Map(), // a base's robots: name -> {link, silent_s, nodes, position, trail}
};
// a team robot's colour, by its place in the base's list (none of them a victim state's)
const TEAM_COLOURS = ['#1f77b4', '#ff7f0e', '#9467bd', '#17becf', '#8c564b', '#e377c2',
  '#7f7f7f', '#bcbd22'];

function svg(tag, attrs, parent) {
  const node = document.createElementNS(SVG_NS, tag);
  for (const [key, value] of Object.entries(attrs)) node.setAttribute(key, value);
  if (parent) parent.appendChild(node);
  return node;
}

function byId(id) { return document.getElementById(id); }

function clear(node) { while (node.firstChild) node.removeChild(node.firstChild); }

// ---------------------------------------------------------------- the connection

function connect() {
  const scheme = location.protocol === 'https:' ? 'wss' : 'ws';
  const ws = new WebSocket(`${scheme}://${location.host}/api/ws`);
  ws.onopen = () => setText('connection', 'connected', 'ok');
  ws.onmessage = (event) => {
    const message = JSON.parse(event.data);
    if (message.type === 'map') onMap(message);
    else if (message.type === 'live') onLive(message);
    else if (message.type === 'team') onTeam(message);
  };
  ws.onclose = () => {
    setText('connection', 'disconnected: retrying', 'bad');
    setTimeout(connect, 1000);
  };
}

function setText(id, text, cls) {
  const node = byId(id);
  node.textContent = text;
  if (cls !== undefined) node.className = cls;
}

// ---------------------------------------------------------------- messages

function onMap(message) {
  view.map = message.map;
  view.truth = message.truth;
  drawTruth();
  drawMap();
  drawVictimList();
  drawSize(null);
  fit();
}

function onLive(message) {
  const trail = message.trail;
  view.trail = trail.from === 0 ? trail.points.slice()
    : view.trail.slice(0, trail.from).concat(trail.points);
  view.pose = message.pose;
  drawPose();
  const mapper = message.mapper;
  const ns = message.source.namespace || '/';
  if (mapper.answering) setText('mapper', `mapper ${ns}: answering`, 'ok');
  else if (mapper.last_answer_s === null) setText('mapper', `mapper ${ns}: not heard yet`, 'bad');
  else setText('mapper', `mapper ${ns}: silent for ${mapper.last_answer_s} s`, 'bad');
  drawSize(message.status);
  drawRates(message.status);
  if (view.pose && outside(view.pose.x, view.pose.y)) fit(); // the robot left the box
}

function onTeam(message) {
  const seen = new Map();
  for (const robot of message.robots) {
    const before = view.team.get(robot.robot);
    const old = before ? before.trail : [];
    const trail = robot.trail.from === 0 ? robot.trail.points.slice()
      : old.slice(0, robot.trail.from).concat(robot.trail.points);
    seen.set(robot.robot, { ...robot, trail });
  }
  view.team = seen;
  drawTeam();
  for (const robot of seen.values()) {
    if (robot.position && outside(robot.position.x, robot.position.y)) { fit(); break; }
  }
}

function linkText(robot) {
  if (robot.link === 'connected') return 'connected';
  if (robot.link === 'silent') return `silent since ${robot.silent_s} s`;
  return robot.link;
}

function drawTeam() {
  const layer = byId('team-layer');
  clear(layer);
  const panel = byId('team-panel');
  panel.hidden = view.team.size === 0;
  const body = byId('team').tBodies[0];
  clear(body);
  let k = 0;
  for (const robot of view.team.values()) {
    const colour = TEAM_COLOURS[k % TEAM_COLOURS.length];
    k += 1;
    const group = svg('g', { id: `team-robot-${robot.robot}`, class: 'team-robot' }, layer);
    svg('polyline', {
      class: 'team-trail', stroke: colour,
      points: robot.trail.map((p) => p.join(',')).join(' '),
    }, group);
    if (robot.position) {
      const mark = svg('circle', {
        class: 'team-position', fill: colour, cx: robot.position.x, cy: robot.position.y,
        r: 0.12,
      }, group);
      svg('title', {}, mark).textContent = `${robot.robot}: ${linkText(robot)}`;
    }
    const row = body.insertRow();
    row.dataset.robot = robot.robot;
    const name = row.insertCell();
    const key = document.createElement('span');
    key.className = 'key';
    key.style.background = colour;
    name.appendChild(key);
    name.appendChild(document.createTextNode(` ${robot.robot}`));
    const link = row.insertCell();
    link.className = robot.link === 'connected' ? 'link ok' : 'link bad';
    link.textContent = linkText(robot);
    row.insertCell().textContent = String(robot.nodes);
  }
}

// ---------------------------------------------------------------- drawing

function drawTruth() {
  const layer = byId('truth');
  clear(layer);
  const truth = view.truth;
  if (!truth) return;
  for (const corners of truth.obstacles) {
    svg('polygon', { class: 'obstacle', points: corners.map((p) => p.join(',')).join(' ') },
      layer);
  }
  for (const decoy of truth.decoys) {
    if (decoy.circle) {
      const [x, y, r] = decoy.circle;
      svg('circle', { class: 'decoy', cx: x, cy: y, r }, layer);
    } else {
      svg('polygon', { class: 'decoy', points: decoy.polygon.map((p) => p.join(',')).join(' ') },
        layer);
    }
  }
  for (const [x, y, r] of truth.victims) {
    svg('circle', { class: 'truth-victim', cx: x, cy: y, r: Math.max(r, 0.15) + 0.1 }, layer);
  }
  const [ex, ey] = truth.entrance;
  svg('circle', { class: 'entrance', cx: ex, cy: ey, r: 0.15 }, layer);
}

function positions() {
  const at = new Map();
  if (view.map) for (const [id, , x, y] of view.map.nodes) at.set(id, [x, y]);
  return at;
}

function drawMap() {
  const edges = byId('edges');
  const nodes = byId('nodes');
  const victims = byId('victim-nodes');
  [edges, nodes, victims].forEach(clear);
  const map = view.map;
  if (!map) return;
  const at = positions();
  for (const [a, b, trusted] of map.edges) {
    const [x1, y1] = at.get(a);
    const [x2, y2] = at.get(b);
    svg('line', { x1, y1, x2, y2, class: trusted ? 'trusted' : 'untrusted' }, edges);
  }
  for (const [id, kind, x, y, fixed] of map.nodes) {
    if (kind !== 'w') continue;
    if (fixed) svg('rect', { x: x - 0.06, y: y - 0.06, width: 0.12, height: 0.12 }, nodes);
    else svg('circle', { cx: x, cy: y, r: 0.06 }, nodes);
  }
  for (const v of map.victims) {
    const classes = ['victim', `state-${v.state}`];
    if (v.merged_into !== null) classes.push('merged');
    if (v.id === view.selected) classes.push('selected');
    const mark = svg('circle', {
      id: `victim-node-${v.id}`, class: classes.join(' '), cx: v.x, cy: v.y, r: 0.16,
    }, victims);
    svg('title', {}, mark).textContent = `victim ${v.id}: ${v.state}`;
    mark.addEventListener('click', () => select(v.id));
    const label = svg('text', { transform: `translate(${v.x + 0.2} ${v.y}) scale(1 -1)` },
      victims);
    label.textContent = `v${v.id}`;
  }
  drawRoute();
}

function drawRoute() {
  const line = byId('route');
  const victim = view.map && view.map.victims.find((v) => v.id === view.selected);
  if (!victim || !victim.route) {
    line.setAttribute('points', '');
    return;
  }
  const at = positions();
  line.setAttribute('points', victim.route.map((id) => at.get(id).join(',')).join(' '));
}

function drawPose() {
  byId('trail').setAttribute('points', view.trail.map((p) => p.join(',')).join(' '));
  const robot = byId('robot');
  const pose = view.pose;
  if (!pose) {
    robot.setAttribute('visibility', 'hidden');
    return;
  }
  robot.setAttribute('visibility', 'visible');
  const degrees = (pose.yaw * 180) / Math.PI;
  robot.setAttribute('transform', `translate(${pose.x} ${pose.y}) rotate(${degrees})`);
}

function drawSize(status) {
  const counts = view.map ? view.map.counts : null;
  const size = status && status.size && status.size.nodes !== undefined ? status.size : counts;
  if (!size) return;
  setText('node-count', String(size.nodes));
  setText('waypoint-count', String(size.waypoints));
  setText('victim-count', String(size.victims));
  setText('edge-count', `${size.edges} (${size.trusted_edges})`);
}

function drawRates(status) {
  const body = byId('rates').tBodies[0];
  clear(body);
  if (!status || !status.rates) return;
  if (!Object.keys(status.rates).length) {
    body.insertRow().insertCell().textContent = 'no input yet';
  }
  for (const [channel, rate] of Object.entries(status.rates)) {
    const row = body.insertRow();
    row.insertCell().textContent = channel;
    row.insertCell().textContent = rate.toFixed(1);
  }
  const extra = `rejected ${status.rejected}, lost by DDS ${status.lost}`;
  setText('diag-message', `${status.level}: ${status.message} (${extra})`,
    status.level === 'OK' ? 'ok' : 'bad');
}

// ---------------------------------------------------------------- the victim list

function drawVictimList() {
  const body = byId('victims').tBodies[0];
  clear(body);
  if (!view.map) return;
  for (const v of view.map.victims) {
    const row = body.insertRow();
    row.dataset.id = v.id;
    if (v.id === view.selected) row.classList.add('selected');
    row.insertCell().textContent = v.id;
    const state = row.insertCell();
    state.className = 'state';
    state.textContent = v.merged_into !== null ? `merged into ${v.merged_into}` : v.state;
    row.insertCell().textContent = v.confidence.toFixed(2);
    row.insertCell().textContent = v.route_m === null ? '-' : `${v.route_m.toFixed(1)} m`;
    const actions = row.insertCell();
    for (const command of COMMANDS) {
      const button = document.createElement('button');
      button.textContent = command;
      button.dataset.command = command;
      button.addEventListener('click', (event) => {
        event.stopPropagation();
        send(v.id, command, button);
      });
      actions.appendChild(button);
    }
    row.addEventListener('click', () => select(v.id));
  }
}

function select(id) {
  view.selected = view.selected === id ? null : id;
  drawMap();
  drawVictimList();
}

async function send(id, command, button) {
  button.disabled = true;
  setText('command-result', `victim ${id}: ${command} sent, waiting for the mapper`, '');
  try {
    const response = await fetch(`/api/victims/${id}/${command}`, { method: 'POST' });
    const answer = await response.json();
    if (answer.ok) setText('command-result', answer.text, 'done');
    else setText('command-result', answer.error, 'error');
  } catch (error) {
    setText('command-result', `victim ${id}: ${command} failed: ${error}`, 'error');
  } finally {
    button.disabled = false;
  }
}

// ---------------------------------------------------------------- the view box

function bounds() {
  const xs = [];
  const ys = [];
  const add = ([x, y]) => { xs.push(x); ys.push(y); };
  if (view.truth) {
    view.truth.obstacles.forEach((corners) => corners.forEach(add));
    add(view.truth.entrance);
  }
  if (view.map) view.map.nodes.forEach(([, , x, y]) => add([x, y]));
  view.trail.forEach(add);
  for (const robot of view.team.values()) robot.trail.forEach(add);
  if (!xs.length) return [-1, -1, 1, 1];
  return [Math.min(...xs), Math.min(...ys), Math.max(...xs), Math.max(...ys)];
}

function outside(x, y) {
  if (!view.box) return true;
  const [bx, by, w, h] = view.box;
  return x < bx || x > bx + w || -y < by || -y > by + h;
}

function setBox(box) {
  view.box = box;
  const [x, y, w, h] = box;
  byId('map').setAttribute('viewBox', `${x} ${y} ${w} ${h}`);
}

function fit() {
  if (view.userBox) return;
  const [x0, y0, x1, y1] = bounds();
  const pad = 0.5;
  // the world group flips y, so the box's top is at -(max y)
  setBox([x0 - pad, -y1 - pad, x1 - x0 + 2 * pad, y1 - y0 + 2 * pad]);
}

function zoom(event) {
  event.preventDefault();
  if (!view.box) return;
  const map = byId('map');
  const point = new DOMPoint(event.clientX, event.clientY)
    .matrixTransform(map.getScreenCTM().inverse());
  const k = event.deltaY < 0 ? 1 / 1.2 : 1.2;
  const [x, y, w, h] = view.box;
  view.userBox = true;
  setBox([point.x - (point.x - x) * k, point.y - (point.y - y) * k, w * k, h * k]);
}

function pan() {
  const map = byId('map');
  let start = null;
  map.addEventListener('mousedown', (event) => {
    if (view.box) start = [event.clientX, event.clientY, view.box];
  });
  window.addEventListener('mouseup', () => { start = null; });
  map.addEventListener('mousemove', (event) => {
    if (!start) return;
    const [cx, cy, [x, y, w, h]] = start;
    const scale = w / map.clientWidth;
    view.userBox = true;
    setBox([x - (event.clientX - cx) * scale, y - (event.clientY - cy) * scale, w, h]);
  });
  map.addEventListener('dblclick', () => { view.userBox = false; fit(); });
  map.addEventListener('wheel', zoom, { passive: false });
}

byId('world').setAttribute('transform', 'scale(1 -1)');
pan();
connect();
