// The REST client. Every error the server gives answers {"detail", "field"}; ApiError carries
// both, with the HTTP status, so callers can tell "no run" (409) from bad input (422).

export class ApiError extends Error {
  constructor(status, detail, field = null) {
    super(detail);
    this.name = "ApiError";
    this.status = status;
    this.field = field;
  }
}

export async function api(method, path, body) {
  const init = { method, headers: {} };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const res = await fetch(path, init);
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
