"""The click app's page query (``?resolution=...``) and its bounded click history; no server, no browser."""

import math
import re

import pytest

from rcm_edu import CameraSpec
from rcm_edu.app import ClickApp
from rcm_edu.errors import InputError
from rcm_edu.pipeline import RESULTS_KEPT
from rcm_edu.query import MAX_APP_RESOLUTION, MAX_QUERY_SEED, RESOLUTIONS, AppQuery, bad_query_html, parse_query

#: Every bad query: too large, overflowing, not numbers, empty, negative, repeated, unknown, too long.
BAD_QUERIES = [
    "resolution=999999x999999",
    "resolution=70000x10",
    "resolution=99999999999999999999x1",
    "resolution=6000x6000",
    "resolution=1920x1080",  # within the bound, but not a size the app offers
    "resolution=abc",
    "resolution=",
    "resolution",
    "resolution=-640x360",
    "resolution=640x-360",
    "resolution=640x360x2",
    "resolution=0x0",
    "resolution=640.0x360",
    "resolution=640x360&resolution=1280x720",
    "resolution=640x360&resolution=640x360",
    "seed=-1",
    "seed=abc",
    "seed=",
    "seed=1e3",
    f"seed={MAX_QUERY_SEED + 1}",
    "seed=" + "9" * 5000,
    "viewer=maybe",
    "viewer=",
    "resolutoin=640x360",
    "template=lab",
    "a=1&b=2&c=3&d=4&e=5&f=6&g=7&h=8&i=9",
    "resolution=" + "1" * 600 + "x1",
    "resolution=640x360%00",
    "resolution=%FF%FE",
]


def test_the_offered_sizes_are_within_the_apps_bound():
    assert RESOLUTIONS
    for width, height in RESOLUTIONS.values():
        assert 0 < width <= MAX_APP_RESOLUTION[0] and 0 < height <= MAX_APP_RESOLUTION[1]


@pytest.mark.parametrize(("query", "expected"), [
    ("", AppQuery()),
    ("resolution=640x360", AppQuery(resolution=(640, 360))),
    ("resolution=1280x720&seed=3&viewer=off", AppQuery((1280, 720), 3, False)),
    ("resolution=640X360", AppQuery(resolution=(640, 360))),
    ("resolution=640%C3%97360", AppQuery(resolution=(640, 360))),  # 640×360, as the menu spells it
    ("viewer=on&seed=0", AppQuery()),
    (f"seed={MAX_QUERY_SEED}", AppQuery(seed=MAX_QUERY_SEED)),
    ("token=abc123&resolution=640x360", AppQuery(resolution=(640, 360))),  # the server's token passes through
])
def test_good_queries_give_the_options(query, expected):
    assert parse_query(query) == expected


@pytest.mark.parametrize("query", BAD_QUERIES)
def test_every_bad_query_gets_a_message_naming_the_parameter(query):
    with pytest.raises(InputError) as caught:
        parse_query(query)
    message = str(caught.value)
    assert len(message) < 300  # a long value is cut, not echoed
    names = {field.split("=")[0] for field in query.split("&")}
    assert any(f"?{name}=" in message for name in names) or "query" in message


def test_each_offered_size_parses_to_itself():
    for width, height in RESOLUTIONS.values():
        assert parse_query(f"resolution={width}x{height}").resolution == (width, height)


def test_the_message_names_the_sizes_offered():
    with pytest.raises(InputError, match=r"1280x720 or 640x360"):
        parse_query("resolution=999999x999999")


def test_the_bad_query_page_escapes_the_message():
    page = bad_query_html('?resolution=<script>alert(1)</script> is not a size')
    assert "<script>" not in page and "&lt;script&gt;" in page
    assert 'class="rcm-bad-query"' in page


def test_a_non_string_query_is_refused():
    with pytest.raises(InputError, match="string"):
        parse_query(None)


def test_the_click_history_is_bounded_and_the_count_goes_on():
    with ClickApp(viewer=False, camera=CameraSpec(640, 360), speed=math.inf, live=False) as app:
        n = RESULTS_KEPT + 7
        for i in range(n):
            app.click(-1 - i, 10)  # outside the image: refused at once, recorded all the same
        assert len(app.results) == RESULTS_KEPT
        assert app.clicks == n
        # The newest are kept, oldest first.
        kept = [int(re.search(r"pixel \((-?\d+)", r.message).group(1)) for r in app.results]
        assert kept == [-1 - i for i in range(n - RESULTS_KEPT, n)]
        assert f">{n}<" in app.status.value  # the status counts every click


def test_unprintable_characters_are_not_echoed():
    with pytest.raises(InputError) as caught:
        parse_query("resolution=64%00%1b[31m0x360")
    assert "\x00" not in str(caught.value) and "\x1b" not in str(caught.value)
