// Calls to the ground-station gateway (`regolith view`). Every call carries the session's bearer
// token, which the gateway forwards to the server: the server's roles decide what this page may do.

const TOKEN_KEY = 'regolith-token';

export function token() {
  return sessionStorage.getItem(TOKEN_KEY) || '';
}

export function setToken(value) {
  sessionStorage.setItem(TOKEN_KEY, value);
}

function headers(extra = {}) {
  const h = { ...extra };
  if (token()) h.Authorization = `Bearer ${token()}`;
  return h;
}

// An error from the gateway: HTTP status plus the gRPC code name and message.
export class ApiError extends Error {
  constructor(status, code, message) {
    super(`${code}: ${message}`);
    this.status = status;
    this.code = code;
  }
}

async function check(response) {
  if (response.ok) return response;
  let body = { code: `HTTP ${response.status}`, message: response.statusText };
  try {
    body = await response.json();
  } catch (_) { /* not JSON: keep the status line */ }
  throw new ApiError(response.status, body.code, body.message);
}

export async function getJson(path) {
  return (await check(await fetch(path, { headers: headers() }))).json();
}

export async function postJson(path, body) {
  const response = await fetch(path, {
    method: 'POST',
    headers: headers({ 'Content-Type': 'application/json' }),
    body: JSON.stringify(body),
  });
  return (await check(response)).json();
}

export async function download(path, fileName) {
  const blob = await (await check(await fetch(path, { headers: headers() }))).blob();
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = fileName;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  return blob.size;
}

// Reads /api/live (NDJSON) and calls onMessage per line until the feed ends; resolves then,
// rejects with ApiError when the gateway refuses it.
export async function readLive(onMessage, signal) {
  const response = await check(await fetch('/api/live', { headers: headers(), signal }));
  const reader = response.body.getReader();
  const decoder = new TextDecoder();
  let buffered = '';
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buffered += decoder.decode(value, { stream: true });
    let newline;
    while ((newline = buffered.indexOf('\n')) >= 0) {
      const line = buffered.slice(0, newline).trim();
      buffered = buffered.slice(newline + 1);
      if (line) onMessage(JSON.parse(line));
    }
  }
}

// Layer values of a tile: base64 little-endian float32, as the gateway packs them.
export function decodeFloats(base64) {
  const text = atob(base64);
  const bytes = new Uint8Array(text.length);
  for (let i = 0; i < text.length; ++i) bytes[i] = text.charCodeAt(i);
  return new Float32Array(bytes.buffer);
}
