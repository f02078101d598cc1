// The big-screen standings: overall (the sum of each round's best run, the
// rules' tie-break) and each round's best runs, read from /api/standings
// (the referee's journal) every two seconds.
import { el } from './live.js';

const $ = (id) => document.getElementById(id);
const kPollMs = 2000;

function cell(text, cls) {
  return el('td', { class: cls || '', text: text === null || text === undefined ? '-' : String(text) });
}

function renderOverall(data) {
  const rounds = data.rounds || [];
  $('overall-head').replaceChildren(el('tr', {},
    ...['Rank', 'Team', 'Score', 'Delivered', 'Time (s)', ...rounds.map((r) => `R${r}`), 'Runs', 'Best', 'Mean']
      .map((h) => el('th', { text: h }))));
  $('overall-body').replaceChildren(...(data.overall || []).map((t) => el('tr', { 'data-team': t.team },
    cell(t.rank), cell(t.name), cell(t.score, 'score'), cell(t.delivered), cell(t.runs ? t.time_s.toFixed(1) : null),
    ...rounds.map((r) => cell(t.best_per_round[String(r)] ? t.best_per_round[String(r)].score : null)),
    cell(t.runs), cell(t.runs ? t.best_score : null), cell(t.runs ? t.mean_score.toFixed(2) : null))));
}

function renderRounds(data, names) {
  $('rounds').replaceChildren(...(data.per_round || []).map((r) => el('section', { class: 'round', 'data-round': String(r.round) },
    el('h2', { text: `Round ${r.round}` }),
    r.entries.length === 0 ? el('p', { text: 'no finished run yet' })
      : el('table', {}, el('tbody', {}, ...r.entries.map((e) => el('tr', { 'data-team': e.team },
        cell(e.rank), cell(names[e.team] || e.team || '(no team)'), cell(e.score, 'score'), cell(e.delivered),
        cell(e.time_s.toFixed(1)))))))));
}

function render(data) {
  const names = {};
  for (const t of data.overall || []) names[t.team] = t.name;
  renderOverall(data);
  renderRounds(data, names);
  const now = data.trial || {};
  $('now').textContent = now.trial_id
    ? `Now: ${names[now.team] || now.team || '(no team)'}, round ${now.round}, run ${now.run || '-'}`
      + (now.run_active ? `, score ${now.score}` : '')
    : 'No trial yet';
  $('badges').replaceChildren(el('span', { class: 'badge ok', text: 'referee' }));
}

async function poll() {
  try {
    const res = await fetch('/api/standings', { cache: 'no-store' });
    const body = await res.json();
    if (!res.ok) throw new Error(body.error || res.statusText);
    render(body);
  } catch (e) {
    $('badges').replaceChildren(el('span', { class: 'badge bad', text: `referee: ${e.message}` }));
  }
  setTimeout(poll, kPollMs);
}

poll();
