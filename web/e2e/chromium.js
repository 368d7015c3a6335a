// Debian's Chromium through playwright-core (nothing downloads a browser),
// for the e2e tests. CHROMIUM overrides /usr/bin/chromium.
import { chromium } from 'playwright-core';

/** Launches headless Chromium with the flags the tests need, plus `args`. */
export function launchChromium(args = []) {
  return chromium.launch({
    executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
    args: [
      '--no-sandbox',
      '--disable-gpu',
      '--disable-background-networking',
      '--disable-component-update',
      '--disable-sync',
      ...args,
    ],
  });
}

/** Records a page's errors, crashes and console errors into `failures` (an array). */
export function watchPage(page, failures) {
  page.on('pageerror', (e) => failures.push(`page error: ${e.message}`));
  page.on('crash', () => failures.push('the page crashed'));
  page.on('console', (m) => {
    if (m.type() === 'error') failures.push(`console error: ${m.text()}`);
  });
  return page;
}
