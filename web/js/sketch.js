// Pointer strokes (mouse, pen, touch) drawn as 2D ink over the face. A
// stroke ends on pointerup; onStroke gets its points in client pixels. A
// second finger cancels the stroke (two fingers orbit and zoom instead).
const MIN_LENGTH_PX = 6;

export class SketchPad {
  // hitFP(x, y): the FP under a press (it is then dragged, or clicked), or null.
  constructor(ink, { enabled, strokes, onStroke, hitFP, onDrag, onClickFP }) {
    this.ink = ink;
    this.ctx = ink.getContext('2d');
    this.enabled = enabled;
    this.onStroke = onStroke;
    this.strokes = strokes || (() => true);
    this.hitFP = hitFP || (() => null);
    this.onDrag = onDrag || (() => {});
    this.onClickFP = onClickFP || (() => {});
    this.dragging = null; // {id, fp, moved}
    this.active = null; // {id, points}
    this.touches = new Set();
    // Registered before OrbitControls' listeners: they see the same events
    // but ignore the primary button in the sketch tool (viewer.setTool).
    ink.addEventListener('pointerdown', (e) => this.down(e));
    ink.addEventListener('pointermove', (e) => this.move(e));
    ink.addEventListener('pointerup', (e) => this.up(e));
    ink.addEventListener('pointercancel', (e) => this.cancel(e));
    ink.addEventListener('contextmenu', (e) => e.preventDefault());
    new ResizeObserver(() => this.resize()).observe(ink.parentElement);
    this.resize();
  }

  resize() {
    const r = window.devicePixelRatio || 1;
    this.ink.width = Math.round(this.ink.clientWidth * r);
    this.ink.height = Math.round(this.ink.clientHeight * r);
    this.ctx.setTransform(r, 0, 0, r, 0, 0);
    this.redraw();
  }

  down(e) {
    if (e.pointerType === 'touch') this.touches.add(e.pointerId);
    if (this.touches.size > 1) { // a second finger: a gesture, not a stroke
      this.active = null;
      return this.redraw();
    }
    if (!this.enabled() || !e.isPrimary || e.button !== 0) return;
    const fp = this.hitFP(e.clientX, e.clientY);
    if (fp) {
      this.dragging = { id: e.pointerId, fp, x: e.clientX, y: e.clientY, moved: false };
      this.ink.setPointerCapture(e.pointerId);
      return;
    }
    if (!this.strokes()) return;
    this.active = { id: e.pointerId, points: [[e.clientX, e.clientY]] };
    this.lastPointerType = e.pointerType;
    this.ink.setPointerCapture(e.pointerId);
    this.redraw();
  }

  move(e) {
    const d = this.dragging;
    if (d && e.pointerId === d.id) {
      if (!d.moved && Math.hypot(e.clientX - d.x, e.clientY - d.y) < MIN_LENGTH_PX) return;
      d.moved = true;
      this.onDrag(d.fp, e.clientX, e.clientY, false);
      return;
    }
    if (!this.active || e.pointerId !== this.active.id) return;
    const events = e.getCoalescedEvents ? e.getCoalescedEvents() : [e];
    for (const c of events.length ? events : [e]) this.active.points.push([c.clientX, c.clientY]);
    this.redraw();
  }

  up(e) {
    this.touches.delete(e.pointerId);
    const d = this.dragging;
    if (d && e.pointerId === d.id) {
      this.dragging = null;
      if (d.moved) this.onDrag(d.fp, e.clientX, e.clientY, true);
      else this.onClickFP(d.fp);
      return;
    }
    if (!this.active || e.pointerId !== this.active.id) return;
    const points = this.active.points;
    points.push([e.clientX, e.clientY]);
    this.active = null;
    let length = 0;
    for (let i = 1; i < points.length; i++)
      length += Math.hypot(points[i][0] - points[i - 1][0], points[i][1] - points[i - 1][1]);
    if (length < MIN_LENGTH_PX) return this.clear(); // a click, not a stroke
    this.pending = points; // stays inked until the server's state arrives
    this.redraw();
    this.onStroke(points);
  }

  cancel(e) {
    if (e) this.touches.delete(e.pointerId);
    this.active = null;
    this.dragging = null;
    this.redraw();
  }

  clear() {
    this.pending = null;
    this.redraw();
  }

  redraw() {
    const ctx = this.ctx;
    ctx.clearRect(0, 0, this.ink.clientWidth, this.ink.clientHeight);
    const rect = this.ink.getBoundingClientRect();
    for (const [points, style] of [[this.pending, '#9fc8ff'], [this.active && this.active.points, '#ffffff']]) {
      if (!points || points.length < 2) continue;
      ctx.strokeStyle = style;
      ctx.lineWidth = 2.5;
      ctx.lineCap = ctx.lineJoin = 'round';
      ctx.beginPath();
      points.forEach(([x, y], i) => (i ? ctx.lineTo(x - rect.left, y - rect.top) : ctx.moveTo(x - rect.left, y - rect.top)));
      ctx.stroke();
    }
  }
}
