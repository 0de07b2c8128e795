"""Short quotes of outside input: what an error answer or a log line may repeat of it.

A client can send a 20 MB string where a map name or an FMEA cause belongs; echoing it back in
a 422 or writing it to the log would let it multiply. `quote` repeats at most a short prefix
and says how long the whole was.
"""

from __future__ import annotations

QUOTE_LIMIT = 48
"""Characters of an input an answer or a log line repeats."""


def quote(value: object, limit: int = QUOTE_LIMIT) -> str:
    """`repr` of `value` (its `str` when not a string), cut to `limit` characters."""
    text = value if isinstance(value, str) else str(value)
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text)} characters)"
