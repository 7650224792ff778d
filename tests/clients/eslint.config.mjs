// The JavaScript lint of `make lint`: the studio's page (browser ES modules) and the test
// harness's Node scripts, with ESLint's recommended rules.
import js from '@eslint/js';
import globals from 'globals';

export default [
  js.configs.recommended,
  {
    files: ['src/studio/web/**/*.js'],
    languageOptions: { sourceType: 'module', globals: globals.browser },
  },
  {
    files: ['tests/clients/**/*.mjs'],
    languageOptions: { sourceType: 'module', globals: { ...globals.node, ...globals.browser } },
  },
  { ignores: ['tests/clients/node_modules/**', 'target/**', 'fuzz/**'] },
];
