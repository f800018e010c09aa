"""The click app's page query (``make app``: ``?resolution=640x360&seed=3&viewer=off``), read without widgets.

:func:`parse_query` turns the query of the page Voila serves (``apps/click_app.ipynb``) into an
:class:`AppQuery`; :func:`bad_query_html` is the page's message for one it refuses (the server's refusal
shows it too, :mod:`rcm_edu.serve`).
"""

from __future__ import annotations

import html
import re
import urllib.parse
from dataclasses import dataclass, replace

from .errors import InputError

#: The resolutions the app offers, (width, height) in pixels (each within :data:`MAX_APP_RESOLUTION`).
RESOLUTIONS = {"1280×720": (1280, 720), "640×360": (640, 360)}
#: The largest camera the app may offer, (width, height) in pixels (a page's kernel holds about 200 MB at 1280x720).
MAX_APP_RESOLUTION = (1920, 1080)

#: The query parameters the page takes; ``token`` (the server's access token) passes through unread.
QUERY_PARAMETERS = ("resolution", "seed", "viewer")
#: The longest query read, characters, and the most ``name=value`` fields in it.
MAX_QUERY_LENGTH, MAX_QUERY_FIELDS = 500, 8
#: The largest scene seed a query may ask for.
MAX_QUERY_SEED = 999_999_999


@dataclass(frozen=True)
class AppQuery:
    """The app's options from the page's query: camera ``resolution`` (width, height) px, scene ``seed``,
    ``viewer`` (the 3-D view on or off)."""

    resolution: tuple[int, int] = (1280, 720)
    seed: int = 0
    viewer: bool = True


def parse_query(query: str) -> AppQuery:
    """The :class:`AppQuery` of a URL query string (without its ``?``); :class:`InputError` for a bad one.

    Nothing is converted before it is checked: a size must be one the app offers
    (:data:`RESOLUTIONS`, spelt ``640x360``), a seed at most nine digits, ``viewer`` ``on`` or ``off``.
    An unknown or repeated parameter is refused, so that a typo is not silently ignored.

    >>> parse_query("resolution=640x360&seed=3")
    AppQuery(resolution=(640, 360), seed=3, viewer=True)
    >>> parse_query("resolution=999999x999999")
    Traceback (most recent call last):
    ...
    rcm_edu.errors.InputError: ?resolution=999999x999999 is not a size the app offers: use 1280x720 or 640x360
    """
    if not isinstance(query, str):
        raise InputError(f"the query must be a string, got {type(query).__name__}")
    if len(query) > MAX_QUERY_LENGTH:
        raise InputError(f"the query is {len(query)} characters long, more than the {MAX_QUERY_LENGTH} read")
    try:
        fields = urllib.parse.parse_qsl(query, keep_blank_values=True, max_num_fields=MAX_QUERY_FIELDS)
    except ValueError:
        raise InputError(f"the query has more than {MAX_QUERY_FIELDS} parameters") from None
    values = {}
    for name, value in fields:
        if name == "token":
            continue
        if name not in QUERY_PARAMETERS:
            known = ", ".join(f"?{p}=" for p in QUERY_PARAMETERS)
            raise InputError(f"?{_shown(name)}= is not a parameter of the app (it takes {known})")
        if name in values:
            raise InputError(f"?{name}= is given twice ({_shown(values[name])!r} and {_shown(value)!r}): give it once")
        values[name] = value.strip()
    sizes = {f"{w}x{h}": (w, h) for w, h in RESOLUTIONS.values()}
    options = AppQuery()
    if "resolution" in values:
        text = values["resolution"].lower().replace("×", "x")
        if text not in sizes:
            raise InputError(f"?resolution={_shown(values['resolution'])} is not a size the app offers: "
                             f"use {' or '.join(sizes)}")
        options = replace(options, resolution=sizes[text])
    if "seed" in values:
        if not re.fullmatch(r"[0-9]{1,9}", values["seed"]):
            raise InputError(f"?seed={_shown(values['seed'])} is not a scene seed: use a whole number "
                             f"from 0 to {MAX_QUERY_SEED}")
        options = replace(options, seed=int(values["seed"]))
    if "viewer" in values:
        if values["viewer"] not in ("on", "off"):
            raise InputError(f"?viewer={_shown(values['viewer'])}: use on or off")
        options = replace(options, viewer=values["viewer"] == "on")
    return options


def bad_query_html(message: str) -> str:
    """The app's message for a bad query, an HTML fragment (the page and the server's refusal show it)."""
    sizes = ", ".join(f"<code>?resolution={w}x{h}</code>" for w, h in RESOLUTIONS.values())
    return (f'<div class="rcm-bad-query"><p style="color:#c00"><b>The app did not start:</b> '
            f"{html.escape(message)}.</p><p>Query parameters: {sizes}, <code>?seed=3</code>, "
            "<code>?viewer=off</code>; none for the defaults (1280x720, seed 0, with the 3-D view).</p></div>")


def _shown(text: str, limit: int = 40) -> str:
    """``text`` for a message: unprintable characters as ``?``, cut to ``limit`` characters."""
    text = "".join(ch if ch.isprintable() else "?" for ch in text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"
