/** Page state in one EventTarget: `set(key, value)` dispatches a `key` event and a `change` event. */

export class Store extends EventTarget {
  constructor(initial = {}) {
    super();
    this._state = { ...initial };
  }

  get(key) {
    return this._state[key];
  }

  /** Replace one value and tell listeners (`detail` is the new value). */
  set(key, value) {
    this._state[key] = value;
    this.dispatchEvent(new CustomEvent(key, { detail: value }));
    this.dispatchEvent(new CustomEvent("change", { detail: { key, value } }));
  }

  /** Subscribe to one key; returns the unsubscribe function. */
  on(key, fn) {
    const handler = (ev) => fn(ev.detail);
    this.addEventListener(key, handler);
    return () => this.removeEventListener(key, handler);
  }
}

/*
 * Keys used by the page:
 *   me         GET /api/me document
 *   plants     GET /api/plants list
 *   plantSpec  the plant as sent in request bodies (id string, {id, params}, or state-space dict)
 *   plant      the plant document (GET /api/plants/{id} or POST /api/plants/describe)
 *   probe      the last probe result for this plant
 *   jacobian   the matrix the learner will use (null: let the server probe)
 *   session    the session document shown in the Lab (null when none)
 *   running    true while a session shown in the Lab is queued or running
 *   lastGains  {plantKey, gains} of the last finished session, for "last learned" initial gains
 */
export const store = new Store({
  me: null,
  plants: [],
  plantSpec: null,
  plant: null,
  probe: null,
  jacobian: null,
  session: null,
  running: false,
  lastGains: null,
});
