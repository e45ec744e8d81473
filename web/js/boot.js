// Start the client, or say plainly why it cannot start: the vendored
// three.js (web/build.sh) is missing, or a module failed to load.
import { showNotice } from './errors.js';

const vendor = await fetch('/vendor/versions.json', { cache: 'no-cache' }).catch(() => null);
if (!vendor || !vendor.ok) {
  showNotice('The browser client\'s vendored modules are missing on this server (<code>web/vendor/</code>). ' +
             'Run <code>bash web/build.sh</code> (it runs <code>npm ci</code>) and reload.');
} else {
  try {
    const { start } = await import('./app.js');
    await start();
  } catch (e) {
    showNotice('The client failed to start: ' + String(e && e.message || e).replace(/</g, '&lt;'));
    throw e;
  }
}
