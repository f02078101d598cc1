// The big-screen clock: time left in the trial, round, run, score and the
// parts grid. Redraws on every message and ten times a second in between
// (the time is extrapolated from the last clock message).
import {
  connectLive, clockNow, currentScore, currentParts, formatClock, formatSeconds, sourceFresh, el,
} from './live.js';

const $ = (id) => document.getElementById(id);

function badge(name, ok) {
  return el('span', { class: `badge ${ok ? 'ok' : 'bad'}`, text: `${name}${ok ? '' : ': no signal'}` });
}

function partCard(p) {
  const block = el('div', { class: `block ${p.color} ${p.state}`, text: String(p.id) });
  block.style.background = { Red: '#d23a32', Green: '#2f9e44', Blue: '#2563d6', White: '#f2f2f2' }[p.color] || '#555';
  const arrival = p.arrival_s === null || p.arrival_s === undefined ? '' : formatSeconds(p.arrival_s);
  return el('div', { class: 'part-card', 'data-part': String(p.id), 'data-state': p.state, 'data-color': p.color },
    el('div', { text: p.state }), block, el('div', { class: 'arr', text: arrival || '\u00a0' }));
}

function render(state) {
  const c = clockNow(state);
  const time = $('time-left');
  if (c) {
    $('round').textContent = c.round;
    $('run').textContent = c.run || '-';
    time.textContent = formatClock(c.trial_left_s);
    time.classList.toggle('idle', !c.trial_active);
    time.classList.toggle('low', c.trial_active && c.trial_left_s !== null && c.trial_left_s < 60);
    $('run-time').textContent = c.run_active || c.run_time_s ? formatClock(c.run_time_s) : '--:--';
    const best = state.clock && state.clock.best_score;
    $('best').textContent = best === null || best === undefined ? '-' : best;
  }
  const score = currentScore(state);
  $('score').textContent = score === null ? '-' : score;
  const clockOk = sourceFresh(state, 'clock_udp') || sourceFresh(state, 'clock');
  const badges = [badge('clock', clockOk), badge('referee', sourceFresh(state, 'referee'))];
  // A fixed seed or draw: the draws were known in advance, and the screen says so.
  if (state.clock && state.clock.rehearsal)
    badges.unshift(el('span', { class: 'badge bad', 'data-testid': 'rehearsal', text: 'REHEARSAL: fixed draw' }));
  if (state.clock && state.clock.team)
    badges.unshift(el('span', { class: 'badge ok', 'data-testid': 'team', text: `Team ${state.clock.team}` }));
  $('badges').replaceChildren(...badges);
  $('parts').replaceChildren(...currentParts(state).map(partCard));
}

const state = connectLive({
  onChange: (s) => render(s),
  onSignal: (on) => document.body.classList.toggle('no-signal', !on),
});
setInterval(() => render(state), 100);
