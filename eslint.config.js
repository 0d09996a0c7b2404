// The dashboard's JavaScript (frontend/): ES modules in the browser, Plotly loaded by a <script>
// tag as a global.  `npx eslint frontend` (scripts/test.sh runs it after ruff).
import js from "@eslint/js";
import globals from "globals";

export default [
  { ignores: ["**/*.min.js", "node_modules/", ".venv/", "test-artifacts/"] },
  js.configs.recommended,
  {
    files: ["frontend/**/*.js"],
    languageOptions: {
      ecmaVersion: "latest",
      sourceType: "module",
      globals: { ...globals.browser, Plotly: "readonly" },
    },
  },
];
