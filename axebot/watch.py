"""What watches a live ``axebot up`` run for its user: one status feed, the terminal
panel on it and, with ``--view``, the web view on it; all closed before the launcher
stops the processes, so no query is left waiting on a hub that is going away."""

from __future__ import annotations

import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

from axebot.live_panel import LivePanel
from axebot.status_feed import StatusFeed
from axebot.web_view import WebView, parse_address
from network import runs
from network.errors import UserError


@contextmanager
def watching(run_dir: Path, scenario: dict[str, Any], duration_s: float | None, view: str | None,
             say: Callable[..., None], json_summary: bool) -> Iterator[None]:
    info = runs.read_run(run_dir)
    try:
        feed = StatusFeed(info).start()
    except UserError as err:
        say(f"axebot: no live panel ({err})")
        yield
        return
    web = None
    try:
        if view is not None:
            host, port = parse_address(view)
            try:
                web = WebView(feed, run_dir, scenario, host, port).start()
            except OSError as err:
                raise UserError(f"--view {view}: cannot listen on {host}:{port} ({err.strerror})") from None
            runs.update_run(run_dir, web_view=web.url)     # where tools (and the tests) find it
            say(f"  web view       {web.page_url}")
            if web.token is not None:
                say(f"  warning        the web view listens on {host}: whoever reaches it sees the run; goals "
                    "need the token in this address (also in credentials/view_token)")
        title = f"axebot run {info.run_id} ({scenario.get('name')})"
        with LivePanel(feed, sys.stderr if json_summary else sys.stdout, duration_s, title):
            yield
    finally:
        if web is not None:
            web.close()
        feed.close()
