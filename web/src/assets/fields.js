// The server names the request field it refused (error.field); the plan and the run panels mark
// the input behind it, one at a time.

import { $ } from './dom.js';

const FIELD_INPUT = {
  tolerance_mm: 'plan-tol', duration: 'plan-timing-value', time_scale: 'plan-timing-value',
  elbow: 'plan-elbow', from: 'from-x', to: 'to-x', candidate: 'candidate-select',
  planner: 'plan-planner', auto: 'plan-auto',
  dt: 'run-dt', horizon: 'run-horizon', controller: 'run-controller', prediction: 'run-prediction',
  feedback: 'run-feedback',
};

export function markField(field) {
  for (const el of document.querySelectorAll('.invalid')) el.classList.remove('invalid');
  const id = FIELD_INPUT[field];
  if (id) $(id).classList.add('invalid');
}
