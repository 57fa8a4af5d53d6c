"""The script console of the web UI: an input line, a Run button and the echo log.

Every command the UI runs (typed here or issued by a menu, a click or a tool) is
echoed as ``> TEXT``; what the session prints (PARTICLE NUMBER, morph summaries) and
errors follow it. Enter in the input line runs it as the button does (the line sits in
a viser form, whose submit is Enter) and empties it; the log sits above the input line,
its newest line last, right over the input, so it is in view whenever the input is. ``Console`` is also the file-like ``stdout`` of the UI's
Session.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Callable

__all__ = ["Console"]


class Console:
    """Echo log (a ring of lines) shown in a markdown element, plus the input line.

    Args:
        max_lines: lines kept.
        shown: lines shown in the page.
    """

    def __init__(self, max_lines: int = 500, shown: int = 18):
        self.lines: deque[str] = deque(maxlen=max_lines)
        self.shown = shown
        self._lock = threading.Lock()
        self._partial = ""
        self._view = None
        self.listeners: list[Callable[[str], None]] = []

    # file-like (Session.stdout)
    def write(self, text: str) -> int:
        """Append printed text; complete lines go to the log."""
        with self._lock:
            self._partial += str(text)
            *done, self._partial = self._partial.split("\n")
        for line in done:
            self.log(line)
        return len(text)

    def flush(self) -> None:
        """Nothing buffered beyond the current partial line."""

    def log(self, line: str) -> None:
        """Add one line to the log and refresh the page."""
        with self._lock:
            self.lines.append(str(line))
        for fn in list(self.listeners):
            fn(line)
        self._render()

    def text(self) -> str:
        """The whole log, one line each."""
        with self._lock:
            return "\n".join(self.lines)

    def build(self, gui, submit: Callable[[str], None]) -> None:
        """Add the console's elements to ``gui`` (a viser GuiApi or folder context)."""
        self._view = gui.add_markdown(self._markdown())
        with gui.add_form(None) as form:
            self._input = gui.add_text("Command", initial_value="",
                                       hint="a script line, e.g. ANIMATE 50; Enter runs it")
        run = gui.add_button("Run command")

        def go(_event) -> None:
            with self._lock:                 # Enter and a click at once: one run
                text = str(self._input.value).strip()
                if text:
                    self._input.value = ""
            if text:
                submit(text)

        run.on_click(go)
        form.on_submit(go)

    def _markdown(self) -> str:
        with self._lock:
            tail = list(self.lines)[-self.shown:]
        body = "\n".join(line.replace("```", "'''") for line in tail)
        return f"```\n{body or '(no commands yet)'}\n```"

    def _render(self) -> None:
        if self._view is not None:
            self._view.content = self._markdown()
