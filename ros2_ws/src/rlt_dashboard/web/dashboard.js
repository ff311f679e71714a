// The RTHT-RLT dashboard page: one WebSocket (/ws) brings the state every update period; plots are drawn with
// uPlot (vendored, MIT). window.rltDash holds the latest state with every plot's data (tests read it).
'use strict';
(function () {
  const $ = (id) => document.getElementById(id);
  const params = new URLSearchParams(location.search);
  if (params.get('token')) {
    sessionStorage.setItem('rltToken', params.get('token'));
    history.replaceState(null, '', location.pathname); // the token leaves the address bar (and its history)
  }
  const token = sessionStorage.getItem('rltToken') || '';
  const dash = window.rltDash = { state: null, series: {}, messages: 0, plots: {}, authorized: false, controls: false };

  const fmtClock = (s) => {
    if (s === null || s === undefined || !isFinite(s)) return '-';
    s = Math.round(s);
    const h = Math.floor(s / 3600), m = Math.floor(s / 60) % 60, r = s % 60;
    return `${h}:${String(m).padStart(2, '0')}:${String(r).padStart(2, '0')}`;
  };
  const num = (v, digits, unit) => (v === null || v === undefined || !isFinite(v)) ? '-' : `${v.toFixed(digits)}${unit || ''}`;
  const mm = (a) => a.map((v) => v === null ? null : v * 1e3);
  const kN = (a) => a.map((v) => v === null ? null : v / 1e3);
  const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' })[c]);

  function size(el) { return { width: Math.max(320, el.clientWidth - 4), height: 250 }; }
  function linePlot(id, ylabel, series, xlabel) {
    const el = $(id);
    const opts = Object.assign(size(el), {
      scales: { x: { time: false } },
      series: [{ label: xlabel || 't (s)' }].concat(series.map((s) => Object.assign({ width: 1.5, points: { show: false }, spanGaps: false }, s))),
      axes: [{ label: xlabel || 'time (s)' }, { label: ylabel }],
      legend: { live: false },
    });
    const u = new uPlot(opts, [[]].concat(series.map(() => [])), el);
    dash.plots[id] = u;
    return u;
  }
  function xyPlot(id, xlabel, ylabel, series) {
    const el = $(id);
    const opts = Object.assign(size(el), {
      mode: 2,
      scales: { x: { time: false, auto: true }, y: { auto: true } },
      series: [{}].concat(series.map((s) => Object.assign({ width: 1.5, paths: uPlot.paths.linear(), points: { show: false } }, s))),
      axes: [{ label: xlabel }, { label: ylabel }],
      legend: { live: false },
    });
    const u = new uPlot(opts, [null].concat(series.map(() => [[], []])), el);
    dash.plots[id] = u;
    return u;
  }

  const plots = {
    cycle: linePlot('cycle-plot', 'displacement (mm)', [
      { label: 'command', stroke: '#6b7280' }, { label: 'measured', stroke: '#dc2626' }], 'time in the cycle (s)'),
    hysteresis: xyPlot('hysteresis-plot', 'displacement (mm)', 'force (kN)', [
      { label: 'previous cycle', stroke: '#cbd5e1' }, { label: 'this cycle (load)', stroke: '#2563eb' }]),
    target: linePlot('target-plot', 'displacement (mm)', [
      { label: 'reference d', stroke: '#9ca3af', dash: [6, 4] }, { label: 'target d_i', stroke: '#059669' }], 'model time (s)'),
    force: linePlot('force-plot', 'force (kN)', [
      { label: 'reference R', stroke: '#9ca3af', dash: [6, 4] }, { label: 'R_i', stroke: '#2563eb' }], 'model time (s)'),
    repeat: linePlot('repeat-plot', 'normalised RMS difference (%)', [
      { label: 'tolerance', stroke: '#dc2626', dash: [6, 4] }, { label: 'error', stroke: '#7c3aed' },
      { label: 'repeated / flagged', stroke: '#f59e0b', width: 0, points: { show: true, size: 7, fill: '#f59e0b' } }], 'step'),
    tracking: linePlot('tracking-plot', 'rms(x - p) / rms(p) (%)', [{ label: 'tracking error', stroke: '#0891b2' }], 'step'),
    ret: linePlot('return-plot', 'displacement (mm)', [
      { label: 'command', stroke: '#6b7280' }, { label: 'measured', stroke: '#dc2626' }], 'time since the abort (s)'),
  };
  window.addEventListener('resize', () => {
    for (const [id, u] of Object.entries(dash.plots)) u.setSize(size($(id)));
  });

  function drawCycle(cur, prev) {
    plots.cycle.setData([cur.t, mm(cur.command), mm(cur.displacement)]);
    const load = (c) => {
      const x = [], y = [];
      for (let i = 0; i < c.t.length; i++) {
        if (c.load[i] && c.displacement[i] !== null && c.force[i] !== null) { x.push(c.displacement[i] * 1e3); y.push(c.force[i] / 1e3); }
      }
      return [x, y];
    };
    const now = load(cur);
    plots.hysteresis.setData([null, prev ? load(prev) : [[], []], now]);
    dash.hysteresisPoints = now[0].length;
    $('hysteresis-plot').dataset.points = String(now[0].length);
    $('cycle-note').textContent = cur.cycle ? `cycle ${cur.cycle}, attempt ${cur.attempt}: ${cur.samples || 0} samples, ${cur.stride > 1 ? `1 in ${cur.stride}` : 'all'} shown` : '';
  }
  function drawHistory(h, tol) {
    plots.target.setData([h.t, mm(h.ref_target), mm(h.target)]);
    plots.force.setData([h.t, kN(h.ref_force), kN(h.force)]);
    const marks = new Set(h.flagged.concat(h.repeated));
    const rep = h.repeatability.map((v) => v === null ? null : v * 100);
    plots.repeat.setData([h.step, h.step.map(() => tol === null ? null : tol * 100), rep,
      h.step.map((s, i) => marks.has(s) ? rep[i] : null)]);
    plots.tracking.setData([h.step, h.tracking_pct]);
    $('history-note').textContent = `${h.steps} steps${h.shown < h.steps ? `, ${h.shown} shown (each bucket's extremes)` : ''}`;
    $('repeat-note').textContent = `repeats ${h.repeats_total}, flagged ${h.flagged_total}` + (tol === null ? '' : `, tolerance ${(tol * 100).toFixed(2)} %`);
  }

  function rows(tbody, list, cells) { // rebuilt only when its text changes (no DOM churn at every message)
    const html = list.map((r) => '<tr>' + cells(r).map((c) => `<td class="${c[1] || ''}">${esc(c[0])}</td>`).join('') + '</tr>').join('');
    if (tbody.rltHtml !== html) { tbody.innerHTML = html; tbody.rltHtml = html; }
  }

  function drawDiagnostics(tables) { // only while its section is open: a table of every figure, rebuilt
    let html = '';
    for (const [name, d] of Object.entries(tables)) {
      html += `<h3>${esc(name)} <span class="muted">${esc(d.message)}</span></h3><table><tbody>` +
        Object.entries(d.values).filter(([k]) => k !== 'lateness_histogram').map(([k, v]) => `<tr><td>${esc(k)}</td><td>${esc(v)}</td></tr>`).join('') + '</tbody></table>';
    }
    $('diagnostics').innerHTML = html;
  }

  function render(s) {
    const t0 = performance.now();
    dash.state = s;
    for (const [k, v] of Object.entries(s.series)) if (!v.same) dash.series[k] = v;
    const p = s.progress;
    $('run').textContent = s.run ? `${s.case} / ${s.run} (${s.method}, ${s.clock})${s.mode === 'bag' ? ' - recorded test' : ''}` : 'waiting for a run...';
    const st = $('state'); st.textContent = p.state; st.className = 'badge ' + p.state;
    $('auth').textContent = s.authenticated === true ? 'authenticated graph' : s.authenticated === false ? 'unauthenticated view (no run key)' : '';
    $('step').textContent = p.step; $('total').textContent = p.total;
    const pct = p.total ? 100 * p.step / p.total : 0;
    $('percent').textContent = pct.toFixed(1); $('bar-fill').style.width = pct + '%';
    $('cycle').textContent = p.cycle || '-'; $('attempt').textContent = p.attempt || '-'; $('phase').textContent = p.phase;
    $('test-time').textContent = fmtClock(p.test_time_s) + ` (${num(p.test_time_s, 1, ' s')})`;
    $('elapsed').textContent = fmtClock(p.elapsed_s);
    $('left').textContent = fmtClock(p.left_s);
    $('planned-left').textContent = p.planned_left_s === null ? 'no plan' : `${fmtClock(p.planned_left_s)} of ${fmtClock(p.planned_test_time_s)}`;
    $('eta').textContent = (p.left_s === null || s.mode === 'bag' || p.state === 'finished' || p.state === 'aborted') ? '-' : new Date(Date.now() + 1e3 * p.left_s).toLocaleString();
    $('message').textContent = p.message;
    const rt = s.realtime;
    $('buffer').textContent = rt.buffer_level_samples === null ? '-' : `${rt.buffer_level_samples}${rt.buffer_capacity_samples === null ? '' : ` / ${rt.buffer_capacity_samples}`} samples`;
    $('buffer-min').textContent = num(rt.buffer_level_min_samples, 0);
    $('underruns').textContent = num(rt.underruns, 0);
    $('play-p99').textContent = num(rt.playback_lateness_p99_s === null ? null : rt.playback_lateness_p99_s * 1e3, 3, ' ms');
    $('stream-p99').textContent = num(rt.stream_lateness_p99_s === null ? null : rt.stream_lateness_p99_s * 1e3, 3, ' ms');
    $('misses').textContent = num(rt.playback_deadline_misses, 0);
    $('missed').textContent = `${s.display_missed.setpoints} setpoint, ${s.display_missed.measurements} measurement` +
      (s.feed_errors.count ? `; ${s.feed_errors.count} malformed messages (${s.feed_errors.last})` : '');
    rows($('nodes').tBodies[0], s.nodes, (n) => [[n.node], [n.state, n.state === 'aborted' ? 'bad' : n.state === 'running' ? 'good' : ''],
      [n.heartbeat_age_s === null ? '-' : `${n.heartbeat_age_s.toFixed(2)} s`, n.heartbeat_age_s > 1.0 && n.state === 'running' ? 'warn' : ''],
      [n.lifecycle || ''], [n.message]]);
    rows($('limits').tBodies[0], s.limits, (l) => [[`${l.limit} (${l.what})`], [`${l.value.toPrecision(4)} ${l.unit}`],
      [`${l.peak.toPrecision(4)} ${l.unit}`], [`${(100 * l.margin).toFixed(1)} %`, l.margin < 0.1 ? 'bad' : l.margin < 0.25 ? 'warn' : 'good']]);
    const rec = s.recorder;
    rows($('recorder').tBodies[0], rec.progress, (r) => [[r.topic], [r.recorded], [r.published === null ? '-' : r.published,
      r.published !== null && r.published !== r.recorded ? 'warn' : '']]);
    $('recorder-summary').textContent = rec.account ? (rec.account.summary || JSON.stringify(rec.account)) :
      rec.announced.length ? `announced: ${rec.announced.join(', ')}` : 'recording (the loss account comes when the bag is closed)';
    const ab = s.abort, banner = $('banner');
    if (ab.aborted) {
      banner.classList.remove('hidden');
      banner.classList.toggle('rest', ab.at_rest);
      const where = ab.displacement_m === null ? '' : ` displacement ${(ab.displacement_m * 1e3).toFixed(3)} mm.`;
      banner.textContent = (ab.at_rest ? 'Stopped: the specimen is at rest.' : 'Stopping: returning the specimen to rest...') + where + (ab.cause ? ` Cause: ${ab.cause}` : '');
    } else banner.classList.add('hidden');
    if ($('diagnostics').parentElement.open) drawDiagnostics(rt.tables);
    const se = s.series;
    if (!se.cycle.same || !se.prev_cycle.same) drawCycle(dash.series.cycle, dash.series.prev_cycle && dash.series.prev_cycle.cycle ? dash.series.prev_cycle : null);
    if (!se.history.same) drawHistory(dash.series.history, s.tolerance);
    if (!se.return.same && dash.series.return.t.length) {
      $('return-card').classList.remove('hidden');
      plots.ret.setSize(size($('return-plot')));
      plots.ret.setData([dash.series.return.t, mm(dash.series.return.command), mm(dash.series.return.displacement)]);
    }
    const live = s.mode === 'live' && (p.state === 'running' || p.state === 'ready' || p.state === 'starting');
    $('stop').disabled = !(dash.controls && dash.authorized && live && !ab.aborted);
    dash.messages += 1;
    dash.renderMs = performance.now() - t0; // what one update costs the page (bench/dashboard.py reads it)
    dash.renderMsMax = Math.max(dash.renderMsMax || 0, dash.renderMs);
  }

  fetch('/api/info', { headers: token ? { 'X-RLT-Token': token } : {} }).then((r) => r.json()).then((i) => {
    dash.controls = i.controls; dash.authorized = i.authorized;
    $('access').textContent = !i.controls ? 'recorded test (read-only)' : i.authorized ? 'controls enabled' : 'read-only: open the URL with the token to control';
  }).catch(() => { $('access').textContent = 'read-only'; });

  let backoff = 500;
  function connect() {
    const ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
    ws.onopen = () => { backoff = 500; const c = $('connection'); c.textContent = 'live'; c.className = 'conn'; };
    ws.onmessage = (ev) => { try { render(JSON.parse(ev.data)); } catch (e) { console.error(e); } };
    ws.onclose = () => {
      const c = $('connection'); c.textContent = 'disconnected: the dashboard stopped or the run ended (retrying)'; c.className = 'conn down';
      dash.series = {}; // the next connection sends every plot again
      setTimeout(connect, backoff); backoff = Math.min(backoff * 2, 5000);
    };
  }
  connect();

  const dialog = $('confirm');
  $('stop').addEventListener('click', () => dialog.showModal());
  $('confirm-no').addEventListener('click', () => dialog.close());
  $('confirm-yes').addEventListener('click', () => {
    dialog.close();
    $('stop').disabled = true;
    fetch('/api/stop', { method: 'POST', headers: { 'X-RLT-Token': token } }).then((r) => r.json().then((b) => ({ r, b })))
      .then(({ r, b }) => { dash.stopAnswer = b; $('message').textContent = r.ok ? `stop: ${b.message}` : `stop refused: ${b.error || b.message}`; })
      .catch((e) => { $('message').textContent = `stop failed: ${e}`; });
  });
})();
