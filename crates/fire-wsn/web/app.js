// fire-wsn dashboard: one page, no framework, no external asset. State comes from
// /api/snapshot and stays current through /api/stream (server-sent events).
'use strict';

const $ = (s) => document.querySelector(s);
const S = { role: null, site: null, snap: null, es: null, sel: null, hist: [], audio: null, reload: null };

const KINDS = {
  heat: 'Heat', rate_of_rise: 'Rate of rise', smoke_co: 'Smoke + CO', heat_co: 'Heat + CO',
  flame_heat: 'Flame + heat', flame: 'Flame', smoke: 'Dense smoke', co: 'High CO',
  threshold_temperature: 'Temperature over threshold', threshold_co: 'CO over threshold',
  threshold_smoke: 'Smoke over threshold', threshold_flame: 'Flame over threshold',
  manual: 'Manual alarm', pre_alarm: 'Pre-alarm', extinguishing: 'Agent released',
  sensor_fault: 'Sensor fault', low_battery: 'Low battery', node_lost: 'Node not heard',
  gateway_lost: 'Gateway not heard', output_fault: 'Output failed', link_fault: 'Link test failed',
  disabled: 'Detection disabled', output_disabled: 'Output disabled', walk_test: 'Walk test',
};
const CLASSES = { alarm: 'ALARM', pre_alarm: 'Pre-alarm', supervisory: 'Supervisory', trouble: 'Trouble', disablement: 'Disabled', test: 'Test' };
const STATES = { normal: 'normal', pre_alarm: 'pre-alarm', alarm: 'alarm', supervisory: 'supervisory', trouble: 'trouble', offline: 'offline', disabled: 'disabled' };

function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'on') for (const [ev, f] of Object.entries(v)) e.addEventListener(ev, f);
    else e.setAttribute(k, v);
  }
  for (const k of kids) e.append(k instanceof Node ? k : document.createTextNode(String(k)));
  return e;
}

function svg(tag, attrs = {}) {
  const e = document.createElementNS('http://www.w3.org/2000/svg', tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  return e;
}

function fmtTime(t) {
  if (t == null) return '–';
  return t > 1e9 ? new Date(t * 1000).toLocaleTimeString() : `${t.toFixed(0)} s`;
}

function fmt(v, unit, digits = 1) {
  return v == null ? 'fault' : `${v.toFixed(digits)} ${unit}`;
}

async function api(path, body) {
  const opts = { credentials: 'same-origin', headers: {} };
  if (body !== undefined) {
    opts.method = 'POST';
    opts.headers['Content-Type'] = 'application/json';
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  const data = await r.json().catch(() => ({}));
  if (!r.ok && !('ok' in data)) {
    const e = new Error(data.error || r.statusText);
    e.status = r.status;
    throw e;
  }
  return data;
}

const siteQ = () => `site=${encodeURIComponent(S.site)}`;

function nodeLabel(n) {
  const v = S.snap && S.snap.nodes.find((x) => x.node === n);
  return v && v.name ? `${v.name} (node ${n})` : `node ${n}`;
}

function where(e) {
  if (e.node != null) return nodeLabel(e.node);
  if (e.kind === 'walk_test') return `zone ${e.gateway}`;
  if (e.gateway) return `gateway ${e.gateway}`;
  return 'whole site';
}

// ---- sound: NFPA 72 temporal-three pattern while an alarm is unacknowledged ----
function audio() {
  if (!S.audio) {
    try { S.audio = new AudioContext(); } catch (_) { return null; }
  }
  if (S.audio.state === 'suspended') S.audio.resume();
  return S.audio;
}

function beep(ctx, at) {
  const o = ctx.createOscillator();
  const g = ctx.createGain();
  o.frequency.value = 950;
  g.gain.value = 0.25;
  o.connect(g).connect(ctx.destination);
  o.start(at);
  o.stop(at + 0.5);
}

setInterval(() => {
  const ringing = S.snap && S.snap.events.some((e) => e.class === 'alarm' && e.state === 'active');
  $('#sound').hidden = !(ringing && (!S.audio || S.audio.state !== 'running'));
  if (!ringing || !S.audio || S.audio.state !== 'running') return;
  const t = S.audio.currentTime;
  for (const k of [0, 1, 2]) beep(S.audio, t + k);
}, 4000);

// ---- commands ----
async function command(c) {
  try {
    const r = await api(`/api/command?${siteQ()}`, c);
    $('#msg').textContent = r.ok ? `Done: ${r.detail}` : `Refused: ${r.detail}`;
  } catch (e) {
    $('#msg').textContent = `Error: ${e.message}`;
  }
  scheduleReload();
}

function cmdButton(label, c, cls = '') {
  return el('button', { class: `cmd ${cls}`, on: { click: () => command(c) } }, label);
}

const operator = () => S.role === 'operator';

// An event's commands for operators (none for viewers): what its state still allows.
function eventButtons(e, ackLabel) {
  if (!operator()) return [];
  const out = [];
  if (e.class === 'test') {
    out.push(cmdButton('End test', { cmd: 'test', zone: e.gateway, on: false }, 'endtest'));
    return out;
  }
  if (e.class === 'disablement') {
    // a disablement ends only by enabling its point
    const point = e.kind === 'disabled' ? { kind: 'node', node: e.node }
      : e.node == null ? { kind: 'speakers' } : { kind: 'release', node: e.node };
    if (e.state === 'active') out.push(cmdButton(ackLabel, { cmd: 'ack', id: e.id }, 'ack'));
    out.push(cmdButton('Enable', { cmd: 'enable', point }, 'enable'));
    return out;
  }
  if (e.state === 'active') out.push(cmdButton(ackLabel, { cmd: 'ack', id: e.id }, 'ack'));
  if (e.state !== 'silenced') out.push(cmdButton('Silence', { cmd: 'silence', id: e.id }, 'silence'));
  out.push(cmdButton('Reset', { cmd: 'reset', id: e.id }, 'reset'));
  return out;
}

// ---- rendering ----
function renderBanner() {
  const b = $('#banner');
  const alarms = S.snap.events.filter((e) => e.class === 'alarm');
  // redraw only on a change: a button must not be replaced under the operator's finger
  const sig = `${S.role}|${S.snap.site}|` + alarms.map((e) => `${e.id}:${e.state}`).join(',');
  if (b.dataset.sig === sig) return;
  b.dataset.sig = sig;
  b.replaceChildren();
  if (!alarms.length) { b.hidden = true; return; }
  const top = alarms[0];
  const more = alarms.length > 1 ? ` (+${alarms.length - 1} more)` : '';
  const agent = top.recommendation ? ` · use ${top.recommendation}` : '';
  b.append(el('span', { class: 'text' },
    `FIRE ALARM · ${where(top)} · ${KINDS[top.kind] || top.kind}${agent} · ${top.state}${more}`));
  b.append(...eventButtons(top, 'Acknowledge'));
  b.classList.toggle('sounding', alarms.some((e) => e.state === 'active'));
  b.dataset.id = top.id;
  b.dataset.state = top.state;
  b.hidden = false;
}

function renderEvents() {
  const tb = $('#events tbody');
  const sig = `${S.role}|${S.snap.site}|` + S.snap.events.map((e) => `${e.id}:${e.state}`).join(',');
  if (tb.dataset.sig === sig) return;
  tb.dataset.sig = sig;
  tb.replaceChildren();
  for (const e of S.snap.events) {
    const acts = el('td', {}, ...eventButtons(e, 'Ack'));
    tb.append(el('tr', { 'data-id': e.id, class: `c-${e.class}` },
      el('td', {}, e.id), el('td', {}, CLASSES[e.class] || e.class),
      el('td', { title: e.detail }, KINDS[e.kind] || e.kind), el('td', {}, where(e)),
      el('td', { class: 'state' }, e.state), el('td', {}, fmtTime(e.raised_at)), acts));
  }
  $('#events').hidden = !S.snap.events.length;
  $('#noevents').hidden = !!S.snap.events.length;
}

function values(r) {
  if (!r) return 'no reading yet';
  const bat = r.battery_pct == null ? 'mains' : `${r.battery_pct} %`;
  return `${fmt(r.temperature_c, '°C')} · ${fmt(r.humidity_pct, '%RH', 0)} · CO ${fmt(r.co_ppm, 'ppm')} · smoke ${fmt(r.smoke_pct_m, '%/m', 2)} · flame ${r.flame == null ? 'fault' : r.flame} · battery ${bat}`;
}

function renderNodes() {
  const g = $('#grid');
  g.replaceChildren();
  for (const n of S.snap.nodes) {
    g.append(el('div', {
      class: `node s-${n.state}${S.sel === n.node ? ' sel' : ''}`, 'data-node': n.node,
      'data-state': n.state, tabindex: 0, on: { click: () => select(n.node) },
    }, el('b', {}, n.name || `node ${n.node}`),
    el('span', { class: 'state' }, STATES[n.state] || n.state), ` · node ${n.node}`,
    el('div', { class: 'vals' }, values(n.record))));
  }
}

function renderZones() {
  const zones = S.snap.zones || [];
  $('#zonebox').hidden = !zones.length;
  const box = $('#zones');
  // redraw only on a change: a button must not be replaced under the operator's finger
  const testing = (z) => S.snap.events.some((e) => e.kind === 'walk_test' && e.gateway === z.name);
  const sig = `${S.role}|${S.snap.site}|` + zones.map((z) => `${z.name}:${z.state}:${testing(z)}`).join(',');
  if (box.dataset.sig === sig) return;
  box.dataset.sig = sig;
  box.replaceChildren();
  for (const z of zones) {
    const acts = [];
    if (operator()) {
      if (!testing(z)) {
        acts.push(el('button', { class: 'cmd test', on: { click: () => {
          const reason = prompt(`Walk test of zone ${z.name}: why?`);
          if (reason) command({ cmd: 'test', zone: z.name, on: true, reason });
        } } }, 'Walk test'));
      }
      if (z.state === 'disabled') {
        acts.push(cmdButton('Enable', { cmd: 'enable_zone', zone: z.name }, 'enable'));
      } else {
        acts.push(el('button', { class: 'cmd disable', on: { click: () => {
          const reason = prompt(`Disable zone ${z.name}: why?`);
          if (reason) command({ cmd: 'disable_zone', zone: z.name, reason });
        } } }, 'Disable'));
      }
    }
    box.append(el('div', { class: `zone s-${z.state}`, 'data-zone': z.name, 'data-state': z.state },
      el('b', {}, z.name + (z.mural ? ' (mural: no water)' : '')),
      el('span', { class: 'state' }, STATES[z.state] || z.state), testing(z) ? ' · walk test' : '',
      ` · nodes ${z.nodes.join(', ')}`, ...acts));
  }
}

function renderPlan() {
  const placed = S.snap.nodes.filter((n) => n.pos);
  $('#planbox').hidden = !placed.length;
  if (!placed.length) return;
  const xs = placed.map((n) => n.pos[0]);
  const ys = placed.map((n) => n.pos[1]);
  // room on the right for the labels
  const [x0, x1, y0, y1] = [Math.min(...xs) - 1.5, Math.max(...xs) + 8, Math.min(...ys) - 1.5, Math.max(...ys) + 1.5];
  const p = $('#plan');
  p.setAttribute('viewBox', `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);
  p.replaceChildren();
  for (const n of placed) {
    const c = svg('circle', { cx: n.pos[0], cy: -n.pos[1], r: 0.55, class: `f-${n.state}`, 'data-node': n.node });
    c.addEventListener('click', () => select(n.node));
    const title = svg('title');
    title.textContent = `${n.name || 'node ' + n.node}: ${STATES[n.state]}`;
    c.append(title);
    const t = svg('text', { x: n.pos[0] + 0.7, y: -n.pos[1] + 0.2 });
    t.textContent = n.name || n.node;
    p.append(c, t);
  }
}

function chart(title, unit, pts) {
  const box = el('div');
  const ok = pts.filter((p) => p[1] != null);
  if (!ok.length) { box.append(el('div', {}, `${title}: no data`)); return box; }
  const ts = ok.map((p) => p[0]);
  const vs = ok.map((p) => p[1]);
  let [lo, hi] = [Math.min(...vs), Math.max(...vs)];
  if (hi - lo < 1e-9) { lo -= 1; hi += 1; }
  const [t0, t1] = [ts[0], Math.max(ts[ts.length - 1], ts[0] + 1)];
  const s = svg('svg', { viewBox: '0 0 300 100', preserveAspectRatio: 'none', class: 'chart' });
  const line = svg('polyline', {
    points: ok.map((p) => `${(300 * (p[0] - t0) / (t1 - t0)).toFixed(1)},${(95 - 90 * (p[1] - lo) / (hi - lo)).toFixed(1)}`).join(' '),
    stroke: title === 'Temperature' ? '#c8102e' : title === 'CO' ? '#e87722' : '#555',
  });
  s.append(line);
  box.append(el('div', {}, `${title} (${unit}): now ${vs[vs.length - 1].toFixed(2)}, min ${Math.min(...vs).toFixed(2)}, max ${Math.max(...vs).toFixed(2)} · ${fmtTime(t0)} – ${fmtTime(t1)}`), s);
  return box;
}

function renderDetail() {
  const d = $('#detail');
  const n = S.snap.nodes.find((x) => x.node === S.sel);
  if (!n) { d.hidden = true; return; }
  d.hidden = false;
  $('#dtitle').textContent = `${n.name || 'node ' + n.node} · node ${n.node} · ${STATES[n.state]}`;
  const bound = n.binding === 'first_report' ? ' (bound at its first report: confirm)' : '';
  $('#dvalues').textContent = `${values(n.record)} · at ${fmtTime(n.t)} · gateway ${n.gateway || '–'}${bound}`;
  const h = S.hist;
  $('#charts').replaceChildren(
    chart('Temperature', '°C', h.map((p) => [p.t, p.temperature_c])),
    chart('CO', 'ppm', h.map((p) => [p.t, p.co_ppm])),
    chart('Smoke', '%/m', h.map((p) => [p.t, p.smoke_pct_m])));
  const c = $('#dcmds');
  c.replaceChildren();
  if (operator()) {
    c.append(cmdButton('Release powder', { cmd: 'extinguish', agent: 'powder', node: n.node }, 'powder'),
      cmdButton('Release water', { cmd: 'extinguish', agent: 'water', node: n.node }, 'water'));
    if (n.state === 'disabled') {
      c.append(cmdButton('Enable node', { cmd: 'enable', point: { kind: 'node', node: n.node } }, 'enable'));
    } else {
      const b = el('button', { class: 'cmd disable', on: { click: () => {
        const reason = prompt(`Disable node ${n.node}: why?`);
        if (reason) command({ cmd: 'disable', point: { kind: 'node', node: n.node }, reason });
      } } }, 'Disable node');
      c.append(b);
    }
  }
}

function renderSite() {
  $('#sitecmds').hidden = !operator();
  const b = $('#sitebuttons');
  b.replaceChildren();
  if (operator()) {
    b.append(cmdButton('Sound alarm everywhere', { cmd: 'alarm', on: true }, 'alarm-on'),
      cmdButton('Stop alarm and speaker', { cmd: 'alarm', on: false }, 'alarm-off'));
  }
  $('#refusedbox').hidden = !operator();
  const tb = $('#refused tbody');
  tb.replaceChildren();
  for (const r of S.snap.refused) {
    tb.append(el('tr', {}, el('td', {}, r.id), el('td', {}, fmtTime(r.t)), el('td', {}, r.role),
      el('td', {}, r.peer), el('td', {}, r.command), el('td', {}, r.detail)));
  }
}

function render() {
  if (!S.snap) return;
  renderBanner();
  renderEvents();
  renderZones();
  renderNodes();
  renderPlan();
  renderDetail();
  renderSite();
}

// ---- data ----
async function reload() {
  S.reload = null;
  try {
    S.snap = await api(`/api/snapshot?${siteQ()}`);
    render();
  } catch (e) {
    if (e.status === 401) return showLogin('Session expired: log in again.');
    $('#msg').textContent = `Error: ${e.message}`;
  }
}

function scheduleReload() {
  if (!S.reload) S.reload = setTimeout(reload, 50);
}

async function select(node) {
  S.sel = node;
  S.hist = [];
  render();
  try { S.hist = await api(`/api/history?${siteQ()}&node=${node}`); } catch (_) { S.hist = []; }
  renderDetail();
}

function onReading(msg) {
  const n = S.snap && S.snap.nodes.find((x) => x.node === msg.reading.record.node);
  if (!n) return scheduleReload(); // a node not yet on the page
  if (n.t == null || msg.reading.t >= n.t) {
    n.t = msg.reading.t;
    n.record = msg.reading.record;
    n.gateway = msg.gateway;
  }
  const card = document.querySelector(`.node[data-node="${n.node}"] .vals`);
  if (card) card.textContent = values(n.record);
  if (S.sel === n.node) {
    const last = S.hist[S.hist.length - 1];
    const r = msg.reading.record;
    if (!last || msg.reading.t >= last.t + 10) {
      S.hist.push({ t: msg.reading.t, temperature_c: r.temperature_c, co_ppm: r.co_ppm, smoke_pct_m: r.smoke_pct_m });
    }
    renderDetail();
  }
}

function stream() {
  if (S.es) S.es.close();
  const es = new EventSource(`/api/stream?${siteQ()}`);
  S.es = es;
  const live = $('#live');
  es.onopen = () => { live.textContent = 'live'; live.classList.add('on'); reload(); };
  es.onerror = () => { live.textContent = 'reconnecting'; live.classList.remove('on'); };
  es.addEventListener('reading', (e) => onReading(JSON.parse(e.data)));
  es.addEventListener('event', scheduleReload);
  es.addEventListener('lagged', scheduleReload);
}

async function start(role, own, roles) {
  S.roles = roles || {};
  S.role = S.roles[own] || role;
  $('#login').hidden = true;
  $('#app').hidden = false;
  $('#logout').hidden = false;
  $('#who').textContent = role;
  let sites = [own];
  try { sites = await api('/api/sites'); } catch (_) { /* keep the own site */ }
  const want = new URLSearchParams(location.hash.slice(1)).get('site');
  S.site = sites.includes(want) ? want : (sites.includes(own) ? own : sites[0]);
  S.role = S.roles[S.site] || S.role;
  $('#who').textContent = S.role;
  const sel = $('#site');
  sel.replaceChildren(...sites.map((s) => el('option', { value: s }, s)));
  sel.value = S.site;
  sel.hidden = sites.length < 2;
  await reload();
  stream();
}

function showLogin(why = '') {
  if (S.es) S.es.close();
  S.role = null;
  $('#login').hidden = false;
  $('#app').hidden = true;
  $('#logout').hidden = true;
  $('#who').textContent = '';
  $('#loginerr').textContent = why;
}

$('#loginform').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  audio(); // a user gesture: sound may play from now on
  try {
    const user = $('#user').value.trim();
    const secret = $('#token').value;
    const body = user ? { user, password: secret } : { token: secret };
    const r = await api('/api/login', body);
    $('#token').value = '';
    start(r.role, r.site, r.roles);
  } catch (e) {
    $('#loginerr').textContent = e.status === 401 ? `Refused: ${e.message}` : e.message;
  }
});

$('#logout').addEventListener('click', async () => {
  await api('/api/logout', {}).catch(() => {});
  showLogin();
});

$('#sound').addEventListener('click', () => audio());

$('#site').addEventListener('change', (ev) => {
  S.site = ev.target.value;
  S.role = (S.roles && S.roles[S.site]) || S.role; // a user's role is per site
  $('#who').textContent = S.role;
  S.sel = null;
  location.hash = `site=${encodeURIComponent(S.site)}`;
  reload();
  stream();
});

api('/api/whoami').then((r) => start(r.role, r.site, r.roles), () => showLogin());
