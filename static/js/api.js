// The REST client. Every error the server gives answers {"detail", "field"}; ApiError carries
// both, with the HTTP status, so callers can tell "no run" (409) from bad input (422).
// A server started with VACUUM_API_TOKEN wants "Authorization: Bearer <token>" on every call:
// the page asks for the token once per tab (kept in sessionStorage, which a tab keeps across
// reloads and never shares) and asks again only when the server refuses it.

const TOKEN_KEY = "vacuum.apiToken";

export function apiToken() {
  return sessionStorage.getItem(TOKEN_KEY);
}

// Ask the person at the page for the token; false when they cancel.
export function askToken(message = "This server needs its API token (VACUUM_API_TOKEN):") {
  const given = window.prompt(message);
  if (!given || !given.trim()) return false;
  sessionStorage.setItem(TOKEN_KEY, given.trim());
  return true;
}

export class ApiError extends Error {
  constructor(status, detail, field = null) {
    super(detail);
    this.name = "ApiError";
    this.status = status;
    this.field = field;
  }
}

function send(method, path, body, token) {
  const init = { method, headers: {} };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  if (token) init.headers.Authorization = `Bearer ${token}`;
  return fetch(path, init);
}

export async function api(method, path, body) {
  const sent = apiToken();
  let res = await send(method, path, body, sent);
  if (res.status === 401) {
    // Requests refused together ask once: the first to get here asks, the others find a
    // token that is no longer the one they sent and retry with it.
    if (apiToken() === sent) {
      sessionStorage.removeItem(TOKEN_KEY);
      askToken(sent ? "The server refused that API token; enter it again:" : undefined);
    }
    const now = apiToken();
    if (now && now !== sent) res = await send(method, path, body, now);
  }
  const text = await res.text();
  let data = null;
  try {
    data = text ? JSON.parse(text) : null;
  } catch {
    // A proxy or a crash can answer plain text; it is still an error worth its status line.
    if (res.ok) throw new ApiError(res.status, `${path}: the answer is not JSON`);
  }
  if (!res.ok) {
    const detail = data && typeof data.detail === "string" ? data.detail : `${res.status} ${res.statusText}`;
    throw new ApiError(res.status, detail, data ? data.field ?? null : null);
  }
  return data;
}
