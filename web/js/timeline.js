// The keyframe timeline: a ruler, the session's keyframes as diamonds, a
// playhead. Click/drag on the track scrubs, drag a keyframe to move it,
// click one to select it. Playback advances the playhead at FPS frames per
// second over the keyframes' span, looping if asked.
export const FPS = 24;

export class Timeline {
  constructor({ onTime, onMoveKey, onSelect }) {
    this.track = document.getElementById('track');
    this.keysEl = document.getElementById('keys');
    this.playhead = document.getElementById('playhead');
    this.durationInput = document.getElementById('duration');
    this.loopInput = document.getElementById('loop');
    Object.assign(this, { onTime, onMoveKey, onSelect });
    this.keys = [];
    this.selected = null;
    this.time = 0;
    this.playing = false;
    this.durationInput.addEventListener('change', () => this.layout());
    this.track.addEventListener('pointerdown', (e) => this.pointerDown(e));
    new ResizeObserver(() => this.layout()).observe(this.track);
  }

  get duration() { return Math.max(1, Number(this.durationInput.value) || 4); }
  get loop() { return this.loopInput.checked; }
  get frame() { return Math.round(this.time * FPS); }

  timeAt(clientX) {
    const r = this.track.getBoundingClientRect();
    const t = ((clientX - r.left) / r.width) * this.duration;
    return Math.min(this.duration, Math.max(0, Math.round(t * FPS) / FPS)); // snap to frames
  }

  xOf(t) { return (t / this.duration) * 100 + '%'; }

  setKeys(keys) {
    this.keys = keys.slice().sort((a, b) => a.time - b.time);
    if (this.selected !== null && !this.keys.some((k) => k.id === this.selected)) this.select(null);
    const last = this.keys.length ? this.keys[this.keys.length - 1].time : 0;
    if (last > this.duration - 0.5) this.durationInput.value = Math.ceil(last + 1);
    this.layout();
  }

  select(id) {
    this.selected = id;
    for (const el of this.keysEl.children) el.classList.toggle('selected', Number(el.dataset.id) === id);
    this.onSelect(id);
  }

  layout() {
    const ruler = document.getElementById('ruler');
    ruler.replaceChildren();
    const step = this.duration > 20 ? 5 : this.duration > 8 ? 2 : 1;
    for (let s = 0; s <= this.duration; s += step) {
      const tick = document.createElement('span');
      tick.style.left = this.xOf(s);
      tick.textContent = s + 's';
      ruler.append(tick);
    }
    this.keysEl.replaceChildren();
    for (const k of this.keys) {
      const d = document.createElement('div');
      d.className = 'key' + (k.id === this.selected ? ' selected' : '');
      d.style.left = this.xOf(k.time);
      d.dataset.id = k.id;
      d.title = `keyframe ${k.id} at ${k.time.toFixed(2)} s`;
      this.keysEl.append(d);
    }
    this.playhead.style.left = this.xOf(this.time);
    document.getElementById('time').textContent = this.time.toFixed(2);
    document.getElementById('frame').textContent = this.frame;
  }

  setTime(t, { fromUser = false } = {}) {
    this.time = t;
    this.playhead.style.left = this.xOf(t);
    document.getElementById('time').textContent = t.toFixed(2);
    document.getElementById('frame').textContent = this.frame;
    this.onTime(t, { fromUser });
  }

  pointerDown(e) {
    if (e.button !== 0) return;
    const keyEl = e.target.closest('.key');
    this.track.setPointerCapture(e.pointerId);
    if (keyEl) {
      const id = Number(keyEl.dataset.id), key = this.keys.find((k) => k.id === id);
      this.select(id);
      let moved = null;
      const move = (ev) => { moved = this.timeAt(ev.clientX); keyEl.style.left = this.xOf(moved); };
      const up = () => {
        this.track.removeEventListener('pointermove', move);
        this.track.removeEventListener('pointerup', up);
        if (moved !== null && Math.abs(moved - key.time) > 1e-9) this.onMoveKey(id, moved);
      };
      this.track.addEventListener('pointermove', move);
      this.track.addEventListener('pointerup', up);
      return;
    }
    this.pause();
    const scrub = (ev) => this.setTime(this.timeAt(ev.clientX), { fromUser: true });
    scrub(e);
    const up = () => {
      this.track.removeEventListener('pointermove', scrub);
      this.track.removeEventListener('pointerup', up);
    };
    this.track.addEventListener('pointermove', scrub);
    this.track.addEventListener('pointerup', up);
  }

  // The span that plays: first to last keyframe.
  span() {
    if (this.keys.length < 2) return null;
    return [this.keys[0].time, this.keys[this.keys.length - 1].time];
  }

  play() {
    const span = this.span();
    if (!span) return false;
    const [t0, t1] = span;
    let start = this.time >= t0 && this.time < t1 ? this.time : t0;
    const began = performance.now();
    this.playing = true;
    document.getElementById('play').textContent = 'Pause';
    const tick = (now) => {
      if (!this.playing) return;
      const elapsed = Math.floor(((now - began) / 1000) * FPS) / FPS; // whole frames at 24 fps
      let t = start + elapsed;
      if (t > t1) {
        if (!this.loop) { this.setTime(t1); this.pause(); return; }
        t = t0 + ((t - t0) % (t1 - t0 || 1));
      }
      if (Math.abs(t - this.time) > 1e-9) this.setTime(t);
      this.raf = requestAnimationFrame(tick);
    };
    this.setTime(start);
    this.raf = requestAnimationFrame(tick);
    return true;
  }

  pause() {
    this.playing = false;
    cancelAnimationFrame(this.raf);
    document.getElementById('play').textContent = 'Play';
  }
}
