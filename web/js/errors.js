// Errors shown in the page (not only the console): a stack of dismissing
// messages at the top right, and one blocking notice for fatal conditions.
const MAX_SHOWN = 4;

export function showError(title, detail = '', { sticky = false } = {}) {
  const box = document.getElementById('errors');
  const item = document.createElement('div');
  const b = document.createElement('b');
  b.textContent = title;
  item.append(b);
  if (detail) item.append(': ' + detail);
  box.prepend(item);
  while (box.children.length > MAX_SHOWN) box.lastChild.remove();
  console.warn('sketchface:', title, detail);
  if (!sticky) setTimeout(() => item.remove(), 8000);
  return item;
}

export function showNotice(html) {
  const n = document.getElementById('notice');
  n.innerHTML = html;
  n.hidden = false;
}

export function hideNotice() {
  document.getElementById('notice').hidden = true;
}
