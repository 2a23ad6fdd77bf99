/**
 * A plant's parameters as the server describes them (`GET /api/plants` → `parameters`:
 * `[{name, label, type: "choice", choices: [{value, label}], default}]`), rendered as form
 * controls. The page knows no plant by name: whatever a plant publishes is shown here.
 */

import { h, uid } from "./dom.js";

/** The parameter values a spec should carry: the defaults, overridden by `values`. */
export function paramValues(parameters, values = {}) {
  const out = {};
  for (const p of parameters || []) {
    const given = values && Object.prototype.hasOwnProperty.call(values, p.name) ? values[p.name] : undefined;
    const known = p.type !== "choice" || (p.choices || []).some((c) => c.value === given);
    out[p.name] = given !== undefined && known ? given : p.default;
  }
  return out;
}

/** The request's plant spec for a catalog id and its parameter values: the id alone when it has none. */
export function plantSpec(id, parameters, values) {
  if (!parameters || !parameters.length) return id;
  return { id, params: paramValues(parameters, values) };
}

/**
 * Build the controls into `host` (its content is replaced). `onChange()` runs when a value
 * changes. Returns `{read(), set(values), controls}`.
 */
export function paramControls(host, parameters, { values = {}, onChange = () => {} } = {}) {
  const current = paramValues(parameters, values);
  const groups = (parameters || []).map((p) => {
    if (p.type === "choice") {
      const name = uid(`param-${p.name}`);
      const radios = (p.choices || []).map((c) => h("input", {
        type: "radio", name, value: c.value, checked: c.value === current[p.name],
        on: { change: () => onChange() },
      }));
      const el = h(
        "fieldset",
        { class: "field radio-row", dataset: { param: p.name, loc: `plant.params.${p.name}` } },
        h("legend", {}, p.label || p.name),
        radios.map((r, i) => h("label", {}, r, ` ${p.choices[i].label || p.choices[i].value}`)),
      );
      return {
        el,
        controls: radios,
        read: () => (radios.find((r) => r.checked) || {}).value ?? p.default,
        set: (v) => radios.forEach((r) => { r.checked = r.value === v; }),
      };
    }
    // Any other type: a text field holding the value as typed (numbers are parsed by the server).
    const id = uid(`param-${p.name}`);
    const input = h("input", {
      id, type: "text", value: current[p.name] ?? "", dataset: { loc: `plant.params.${p.name}` },
      on: { change: () => onChange() },
    });
    const el = h("div", { class: "field", dataset: { param: p.name } }, h("label", { htmlFor: id }, p.label || p.name), input);
    return { el, controls: [input], read: () => input.value, set: (v) => { input.value = v ?? ""; } };
  });
  host.replaceChildren(...groups.map((g) => g.el));
  return {
    controls: groups.flatMap((g) => g.controls),
    read() {
      const out = {};
      (parameters || []).forEach((p, i) => { out[p.name] = groups[i].read(); });
      return out;
    },
    set(vals) {
      const v = paramValues(parameters, vals);
      (parameters || []).forEach((p, i) => groups[i].set(v[p.name]));
    },
  };
}
