// ESLint flat config for the static front end (ES modules in the browser, no build step) and
// its node --test unit tests.
import js from "@eslint/js";
import globals from "globals";

export default [
  { ignores: ["frontend/vendor/**", "node_modules/**", "artifacts/**"] },
  js.configs.recommended,
  {
    files: ["frontend/js/**/*.js"],
    languageOptions: {
      ecmaVersion: 2022,
      sourceType: "module",
      globals: { ...globals.browser },
    },
    rules: {
      "no-unused-vars": ["error", { args: "after-used", argsIgnorePattern: "^_" }],
      "no-var": "error",
      "prefer-const": "error",
      eqeqeq: ["error", "always", { null: "ignore" }],
      "no-implicit-globals": "error",
      "no-shadow": "error",
    },
  },
  {
    // Runs before the modules, as a classic script, to set the theme before first paint.
    files: ["frontend/js/theme-init.js"],
    languageOptions: { sourceType: "script", globals: { ...globals.browser } },
    rules: { "no-var": "off" },
  },
  {
    files: ["tests/js/**/*.js", "eslint.config.js"],
    languageOptions: { ecmaVersion: 2022, sourceType: "module", globals: { ...globals.node } },
  },
];
