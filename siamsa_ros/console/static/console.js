// The SiamSA console page: no build step, no library. Talks only to this page's server.
'use strict';
(function () {
  const token = new URLSearchParams(window.location.search).get('token') || '';
  const canvas = document.getElementById('image');
  const ctx = canvas.getContext('2d');
  const statusEl = document.getElementById('status');
  const messageEl = document.getElementById('message');
  const state = {
    image: null, imageStamp: '0', w: 0, h: 0, box: null, status: null,
    drag: null, historyS: 20, series: [], latencies: [], drawn: 0,
  };
  window.siamsaConsole = state;  // read by the browser test and the latency benchmark

  function headers() {
    const h = {'Content-Type': 'application/json'};
    if (token) h['Authorization'] = 'Bearer ' + token;
    return h;
  }

  async function post(path, body) {
    const response = await fetch(path, {method: 'POST', headers: headers(),
                                        body: JSON.stringify(body)});
    const answer = await response.json().catch(() => ({error: response.statusText}));
    messageEl.textContent = response.ok ? '' : (response.status + ': ' + answer.error);
    return response.ok;
  }

  // Camera image px (boxes, clicks) from the mouse; the canvas may hold a shrunk image.
  function toImage(event) {
    const rect = canvas.getBoundingClientRect();
    return [(event.clientX - rect.left) * (state.w || canvas.width) / rect.width,
            (event.clientY - rect.top) * (state.h || canvas.height) / rect.height];
  }

  function clamp(v, lo, hi) { return Math.min(Math.max(v, lo), hi); }

  canvas.addEventListener('mousedown', (event) => {
    if (!state.w) return;
    // The image stays still while the box is drawn: the box belongs to that image (its
    // stamp), which the tracker finds in its frame buffer (about 1 s at 10 Hz by default).
    state.drag = {start: toImage(event), end: toImage(event), stamp: state.imageStamp,
                  image: state.image};
  });
  canvas.addEventListener('mousemove', (event) => {
    if (state.drag) { state.drag.end = toImage(event); draw(); }
  });
  window.addEventListener('mouseup', (event) => {
    const drag = state.drag;
    if (!drag) return;
    state.drag = null;
    drag.end = toImage(event);
    const x0 = clamp(Math.min(drag.start[0], drag.end[0]), 0, state.w);
    const y0 = clamp(Math.min(drag.start[1], drag.end[1]), 0, state.h);
    const x1 = clamp(Math.max(drag.start[0], drag.end[0]), 0, state.w);
    const y1 = clamp(Math.max(drag.start[1], drag.end[1]), 0, state.h);
    setTimeout(() => {  // the tracker says nothing on a rejected init: tell the operator
      if (!state.status || state.status.status === 'idle') {
        messageEl.textContent = 'the tracker did not start: a click may have found no ' +
          'confident box (click again or drag a box), a drag may be slower than its frame ' +
          'buffer (frame_buffer_size images); see its log';
      }
    }, 3000);
    if (x1 - x0 < 4 && y1 - y0 < 4) {
      post('/api/point', {point: [clamp(drag.start[0], 0, state.w - 0.01),
                                  clamp(drag.start[1], 0, state.h - 0.01)],
                          stamp_ns: drag.stamp});
    } else {
      post('/api/box', {box: [x0, y0, x1 - x0, y1 - y0], stamp_ns: drag.stamp});
    }
    draw();
  });
  document.getElementById('reset').addEventListener('click', () => post('/api/reset', {}));

  function draw() {
    const image = state.drag ? state.drag.image : state.image;
    if (image) ctx.drawImage(image, 0, 0, canvas.width, canvas.height);
    const k = state.w ? canvas.width / state.w : 1;  // camera px -> canvas px
    const box = state.box;
    if (state.boxStamp) {  // the box was computed on an older image than the one shown
      const lag = Number((BigInt(state.imageStamp) - BigInt(state.boxStamp)) / 1000000n);
      document.getElementById('lag').textContent = String(lag);
    }
    if (box && state.status && state.status.status !== 'idle') {
      ctx.lineWidth = 2;
      ctx.strokeStyle = state.status.status === 'tracking' ? '#00e676' :
        (state.status.status === 'lost' ? '#ff1744' : '#ffd600');
      ctx.strokeRect(box[0] * k, box[1] * k, box[2] * k, box[3] * k);
    }
    if (state.drag) {
      const [ax, ay] = state.drag.start, [bx, by] = state.drag.end;
      ctx.setLineDash([6, 4]); ctx.strokeStyle = '#40c4ff'; ctx.lineWidth = 2;
      ctx.strokeRect(Math.min(ax, bx) * k, Math.min(ay, by) * k, Math.abs(bx - ax) * k,
                     Math.abs(by - ay) * k);
      ctx.setLineDash([]);
    }
  }

  function plot(id, names, colors, now) {
    const c = document.getElementById(id), g = c.getContext('2d');
    g.clearRect(0, 0, c.width, c.height);
    const points = state.series.filter((p) => now - p.t <= state.historyS * 1000);
    g.font = '12px sans-serif';
    names.forEach((name, i) => {
      const values = points.map((p) => p[name]).filter((v) => v !== null && isFinite(v));
      if (!values.length) return;
      let lo = Math.min(...values), hi = Math.max(...values);
      if (hi - lo < 1e-6) { lo -= 0.5; hi += 0.5; }
      g.strokeStyle = colors[i]; g.fillStyle = colors[i]; g.beginPath();
      let started = false;
      points.forEach((p) => {
        const v = p[name];
        if (v === null || !isFinite(v)) { started = false; return; }
        const x = c.width * (1 - (now - p.t) / (state.historyS * 1000));
        const y = c.height - 4 - (c.height - 8) * (v - lo) / (hi - lo);
        if (started) g.lineTo(x, y); else g.moveTo(x, y);
        started = true;
      });
      g.stroke();
      g.fillText(name + ' ' + values[values.length - 1].toFixed(3) + '  [' + lo.toFixed(2) +
                 ', ' + hi.toFixed(2) + ']', 6 + i * 200, 14);
    });
  }

  function replot() {
    const now = Date.now();
    plot('score-plot', ['score'], ['#ffab40'], now);
    plot('xyz-plot', ['X', 'Y', 'Z'], ['#ef5350', '#66bb6a', '#42a5f5'], now);
  }
  setInterval(replot, 250);

  function onEvent(event) {
    const now = Date.now();
    if (event.type === 'status') {
      state.status = event;
      statusEl.textContent = event.status;
      statusEl.className = event.status;
      document.getElementById('score').textContent =
        event.score === null ? '-' : event.score.toFixed(3);
      document.getElementById('step').textContent = event.step_ms || '-';
      state.series.push({t: now, score: event.score, X: null, Y: null, Z: null});
    } else if (event.type === 'box') {
      state.box = event.box;
      state.boxStamp = event.stamp_ns;
    } else if (event.type === 'position') {
      const [x, y, z] = event.xyz;
      document.getElementById('xyz').textContent =
        x.toFixed(2) + ' / ' + y.toFixed(2) + ' / ' + z.toFixed(2);
      state.series.push({t: now, score: null, X: x, Y: y, Z: z});
    }
    while (state.series.length && now - state.series[0].t > state.historyS * 1000) {
      state.series.shift();
    }
  }

  async function onFrame(buffer, socket) {
    const length = new DataView(buffer).getUint32(0, false);
    const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, length)));
    const blob = new Blob([new Uint8Array(buffer, 4 + length)], {type: 'image/jpeg'});
    const bitmap = await createImageBitmap(blob);
    const jw = header.jpeg_w || header.w, jh = header.jpeg_h || header.h;
    if (canvas.width !== jw || canvas.height !== jh) {
      canvas.width = jw; canvas.height = jh;
      canvas.style.width = header.w + 'px';  // shown at the camera's size (max-width: 100%)
    }
    const held = state.drag && state.drag.image === state.image;
    if (state.image && state.image.close && !held) state.image.close();
    state.image = bitmap; state.imageStamp = header.stamp_ns;
    state.w = header.w; state.h = header.h;
    draw();
    // Stamps are the publisher's wall clock (ns); on one machine the browser shares it.
    state.latencies.push(Date.now() - Number(BigInt(header.stamp_ns) / 1000000n));
    if (state.latencies.length > 5000) state.latencies.shift();
    state.drawn += 1;
    // Drawn: the server sends the next image only now, so a slow page skips, never queues.
    if (socket.readyState === WebSocket.OPEN) socket.send('{"type": "ack"}');
  }

  function connect() {
    const scheme = window.location.protocol === 'https:' ? 'wss://' : 'ws://';
    const query = token ? '?token=' + encodeURIComponent(token) : '';
    const socket = new WebSocket(scheme + window.location.host + '/ws' + query);
    socket.binaryType = 'arraybuffer';
    socket.onmessage = (message) => {
      if (typeof message.data === 'string') onEvent(JSON.parse(message.data));
      else onFrame(message.data, socket);
    };
    socket.onclose = () => { statusEl.textContent = 'disconnected'; setTimeout(connect, 1000); };
  }

  fetch('/api/state', {headers: headers()}).then((r) => r.json()).then((s) => {
    if (s.history_s) state.historyS = s.history_s;
  }).catch(() => {});
  connect();
})();
