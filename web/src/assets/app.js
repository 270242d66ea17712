// armop operator UI, the composition root: creates the panels, hands each the others it reads,
// and runs the start-up. Each panel owns its state and its listeners (see its module).

import { $ } from './dom.js';
import { Workspace } from './workspace.js';
import { History } from './history.js';
import { CameraPanel } from './camera.js';
import { Session, VIEWER_TIP } from './session.js';
import { StatusBar } from './status.js';
import { PathPanel } from './path.js';
import { PlanPanel } from './plan.js';
import { RunPanel } from './run.js';
import { LiveView } from './live.js';

function boot() {
  // The API client exists only after the token: these two come with it in start().
  let history = null;
  let camera = null;

  // Several panels are created before the ones they call back; the arrows below only run on
  // events after boot, when every const is set.
  const session = new Session();
  const ws = new Workspace($('workspace'), {
    onPick: (p) => path.pick(p),
    onCursor: (p) => {
      $('ws-cursor').textContent = p ? `x ${p[0].toFixed(3)} m  y ${p[1].toFixed(3)} m` : '';
    },
  });
  const status = new StatusBar({
    session,
    ws,
    onStatus: (s) => {
      if (s.run) live.follow(s.run.id);
      run.offerFeedback(s.backend);
      if (camera) camera.update(s);
      updateControls();
    },
  });
  const path = new PathPanel({
    session,
    ws,
    status,
    planDetail: () => plan.current && plan.current.detail,
    onMode: (mode) => plan.followMode(mode),
    onSourceChanged: () => plan.clear(),
    onChange: updateControls,
  });
  const plan = new PlanPanel({ session, ws, path, onChange: updateControls });
  const live = new LiveView({
    session,
    ws,
    status,
    plan,
    onRunEnded: () => { if (history) history.refresh(); },
    onHistoryShown: () => { if (history) history.refresh(); },
  });
  const run = new RunPanel({
    session,
    status,
    plan,
    onStarted: (id) => {
      live.attach(id, { live: true });
      live.setView('live');
      status.refresh();
    },
    onChange: updateControls,
  });

  function updateControls() {
    const op = session.isOperator();
    plan.updateButton(op);
    run.updateStart(op);
    // A viewer's server refuses every change; the inputs say so before anyone tries.
    for (const el of document.querySelectorAll('#sidebar input, #sidebar select, #sidebar .op')) {
      if (op) continue;
      el.disabled = true;
      el.title = VIEWER_TIP;
    }
    $('file-label').classList.toggle('disabled', !op);
    $('file-label').title = op ? 'Choose an SVG drawing' : VIEWER_TIP;
    $('file-input').disabled = !op;
  }

  function applyScene(scene) {
    ws.setScene(scene);
    plan.applyScene(scene);
    run.applyScene(scene);
    document.title = `armop · ${scene.name || 'scene'}`;
  }

  async function start() {
    if (!(await session.reach())) return;
    status.showRole();
    updateControls();
    const scene = await session.loadScene();
    if (!scene) return;
    applyScene(scene);
    history = new History(session.api, { isOperator: () => session.isOperator() });
    camera = new CameraPanel(session.api);
    await status.refresh();
    session.connectStream({
      hello: (d) => { if (d.status) status.apply(d.status); },
      state: (d) => {
        status.onState(d);
        if (d.run_id) live.follow(d.run_id);
      },
      samples: (d) => live.onSamples(d),
      run: (d) => {
        live.onRunEvent(d);
        status.refresh();
      },
      plan: (d) => plan.onEvent(d),
      path: () => {},
    }, () => {
      // Whatever happened while we were away: catch up on the run's samples and the history.
      live.catchUp();
      if (history) history.refresh();
      plan.resume();
    });
    setInterval(() => status.refresh(), 1000);
    await history.refresh();
    await plan.restoreLatest();
    const active = status.current && status.current.run;
    live.showInitial(active && active.id, history.runs.length ? history.runs[0].id : null);
    updateControls();
  }

  if (session.takeToken()) start();
}

boot();
