// The WebSocket to the viewer (services/viewer/web/pose_message.py and link_messages.py have the
// protocol): poses in, applied at once and acknowledged with the page's times; pings answered (the
// viewer's clock offset); frames shown and the page's fps reported. Reconnects by itself (a
// restarted viewer, a network blip): the viewer then sends the scan again and the poses resume.
const POSE = 1, APPLIED = 2, SHOWN = 3, STATS = 4, PING = 5, PONG = 6;

export const pageMs = () => performance.timeOrigin + performance.now();

export class Link {
  // url: ws(s)://host/ws[?token=]; on: {open, close, text(msg), pose(p)}; poseBytes, moving: config.json's
  constructor(url, on, poseBytes, nMoving) {
    this.url = url;
    this.on = on;
    this.poseBytes = poseBytes;
    this.nMoving = nMoving;
    this.backoff = 250;
    this.ws = null;
    this.connects = 0;
    this.connect();
  }

  connect() {
    const ws = this.ws = new WebSocket(this.url);
    ws.binaryType = 'arraybuffer';
    ws.onopen = () => { this.backoff = 250; this.connects++; this.on.open(); };
    ws.onmessage = (e) => this.message(e.data);
    ws.onclose = () => {
      this.on.close();
      setTimeout(() => this.connect(), this.backoff);
      this.backoff = Math.min(this.backoff * 2, 2000);
    };
  }

  get open() { return this.ws !== null && this.ws.readyState === WebSocket.OPEN; }

  send(buf) { if (this.open) this.ws.send(buf); }

  message(data) {
    const t0 = pageMs();
    if (typeof data === 'string') {
      let m;
      try { m = JSON.parse(data); } catch (e) { return; }
      this.on.text(m);
      return;
    }
    const dv = new DataView(data);
    const kind = dv.getUint8(0);
    if (kind === POSE && data.byteLength === this.poseBytes) {
      const q = new Float32Array(4 * this.nMoving);
      for (let k = 0; k < q.length; k++) q[k] = dv.getInt16(28 + 2 * k, true) / 32767;
      const p = { scanLo: dv.getUint16(2, true), number: dv.getUint32(4, true),
                  stampNs: dv.getBigInt64(8, true), root: [dv.getFloat32(16, true), dv.getFloat32(20, true),
                  dv.getFloat32(24, true)], q, receivedMs: t0 };
      this.on.pose(p);
      const b = new DataView(new ArrayBuffer(24));
      b.setUint8(0, APPLIED);
      b.setUint32(4, p.number, true);
      b.setFloat64(8, t0, true);
      b.setFloat64(16, pageMs(), true);
      this.send(b.buffer);
    } else if (kind === PING && data.byteLength === 16) {
      const b = new DataView(new ArrayBuffer(16));
      b.setUint8(0, PONG);
      b.setUint32(4, dv.getUint32(4, true), true);
      b.setFloat64(8, t0, true);
      this.send(b.buffer);
    }
  }

  // the first frame rendered with pose `number` is on screen (well: handed to the compositor)
  shown(number) {
    const b = new DataView(new ArrayBuffer(16));
    b.setUint8(0, SHOWN);
    b.setUint32(4, number, true);
    b.setFloat64(8, pageMs(), true);
    this.send(b.buffer);
  }

  stats(xr, frames, fps) {
    const b = new DataView(new ArrayBuffer(16));
    b.setUint8(0, STATS);
    b.setUint8(1, xr ? 1 : 0);
    b.setUint32(4, frames >>> 0, true);
    b.setFloat32(8, fps, true);
    this.send(b.buffer);
  }
}
