// The panic path end to end, in its own process (a panic poisons the
// instance): the hook keeps the message, the call throws a
// NexusPanicError that carries it, and later calls refuse clearly.
import { test } from 'node:test';
import assert from 'node:assert/strict';

import * as nexus from '../src/index.js';

await nexus.ready;

test('a wasm panic becomes a NexusPanicError with its message', () => {
  const errors = [];
  const original = console.error;
  console.error = (...args) => errors.push(args.join(' '));
  try {
    assert.throws(() => nexus.__testPanic('boom from the test'), {
      name: 'NexusPanicError',
      message: /internal error \(wasm panic\): .*boom from the test/s,
    });
  } finally {
    console.error = original;
  }
  assert.ok(errors.some((e) => e.includes('nexus-wasm panicked') && e.includes('boom from the test')), errors.join('\n'));
  assert.throws(() => nexus.version(), { name: 'NexusPanicError', message: /panicked earlier/ });
});
