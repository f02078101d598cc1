// The live match state in the browser: one EventSource on /events, a full
// snapshot first and updates after it, and a watchdog. The gateway sends a
// "status" event every second, so silence for WATCHDOG_MS means the stream is
// dead even when the socket looks open: say "no signal" and reconnect.
export const WATCHDOG_MS = 3000;
export const STALE_SOURCE_S = 3;

export const COLORS = {
  Red: '#d23a32',
  Green: '#2f9e44',
  Blue: '#2563d6',
  White: '#f2f2f2',
};

export function connectLive({ onChange, onSignal }) {
  const state = {
    referee: null,
    clock: null,
    camera: null,
    events: [],
    status: null,
    commandsEnabled: false,
    tokenHeader: 'X-Raf-Token',
    received: {}, // event name -> performance.now() of the last message
    trialDurationS: 600,
  };
  let source = null;
  let lastMessage = 0;
  let signal = false;
  let maxEvents = 200;

  const setSignal = (on) => {
    if (on !== signal) {
      signal = on;
      onSignal(on);
    }
  };

  const handlers = {
    snapshot: (d) => {
      state.referee = d.referee;
      state.clock = d.clock;
      state.camera = d.camera;
      state.events = d.events || [];
      state.status = d.status;
      state.commandsEnabled = !!d.commands_enabled;
      state.tokenHeader = d.token_header || state.tokenHeader;
      state.trialDurationS = d.trial_duration_s || state.trialDurationS;
      maxEvents = Math.max(maxEvents, state.events.length);
      const now = performance.now();
      for (const k of ['referee', 'clock', 'camera']) state.received[k] = now;
    },
    referee: (d) => { state.referee = d; },
    clock: (d) => { state.clock = d; },
    camera: (d) => { state.camera = d; },
    status: (d) => { state.status = d; },
    event: (d) => {
      state.events.push(d);
      if (state.events.length > maxEvents) state.events.splice(0, state.events.length - maxEvents);
    },
  };

  const open = () => {
    if (source) source.close();
    source = new EventSource('/events');
    lastMessage = performance.now();
    for (const [name, apply] of Object.entries(handlers)) {
      source.addEventListener(name, (e) => {
        let data;
        try {
          data = JSON.parse(e.data);
        } catch (err) {
          console.warn('bad event', name, err);
          return;
        }
        lastMessage = performance.now();
        state.received[name] = lastMessage;
        apply(data);
        setSignal(true);
        onChange(state, name);
      });
    }
    // EventSource retries by itself after a dropped connection; an HTTP error
    // closes it for good, which the watchdog below repairs.
    source.onerror = () => {
      if (source.readyState === EventSource.CLOSED) setSignal(false);
    };
  };

  setInterval(() => {
    if (performance.now() - lastMessage > WATCHDOG_MS) {
      setSignal(false);
      open();
    }
  }, 1000);
  open();
  return state;
}

// Seconds since the gateway last heard a source (from the status heartbeat),
// or null when it never did.
export function sourceAge(state, name) {
  const s = state.status && state.status.sources && state.status.sources[name];
  if (!s || s.age_s === null || s.age_s === undefined) return null;
  return s.age_s;
}

// Fresh: the gateway heard the source recently, and we heard the gateway.
export function sourceFresh(state, name) {
  const age = sourceAge(state, name);
  const heard = performance.now() - (state.received.status || state.received.snapshot || 0);
  return age !== null && age < STALE_SOURCE_S && heard < WATCHDOG_MS;
}

// The clock extrapolated from its last message: the gateway relays the
// clock's own figures, the page only adds the time since it received them.
export function clockNow(state) {
  const c = state.clock;
  if (!c) return null;
  const since = (performance.now() - (state.received.clock || performance.now())) / 1000;
  const running = c.run_active ? since : 0;
  let left = c.trial_left_s;
  if (left !== null && left !== undefined && c.trial_active) left = Math.max(0, left - since);
  return { ...c, run_time_s: (c.run_time_s || 0) + running, trial_left_s: left };
}

// The score: the referee's when it has spoken, else the clock's copy.
export function currentScore(state) {
  if (state.referee) return state.referee.score;
  if (state.clock && state.clock.score !== null && state.clock.score !== undefined) return state.clock.score;
  return null;
}

// Parts for the grid: the referee's (type, state, points), else the clock's.
export function currentParts(state) {
  if (state.referee && state.referee.parts && state.referee.parts.length) return state.referee.parts;
  if (state.clock && state.clock.parts) return state.clock.parts;
  return [];
}

export function formatClock(seconds) {
  if (seconds === null || seconds === undefined || Number.isNaN(seconds)) return '--:--';
  const s = Math.max(0, Math.floor(seconds));
  return `${String(Math.floor(s / 60)).padStart(2, '0')}:${String(s % 60).padStart(2, '0')}`;
}

export function formatSeconds(s) {
  return s === null || s === undefined ? '' : `${Number(s).toFixed(1)} s`;
}

export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') node.className = v;
    else if (k === 'text') node.textContent = v;
    else node.setAttribute(k, v);
  }
  for (const c of children) node.append(c);
  return node;
}
