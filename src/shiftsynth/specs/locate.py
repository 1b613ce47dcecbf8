"""Find the line and column of every key in a TOML text.

``tomllib`` parses values but forgets positions; error messages must name
``file:line``. This scanner walks the text once, tracking table headers,
dotted keys, inline tables and multi-line arrays, and records where each key
path is defined. It never needs to be right about values: ``tomllib`` is the
parser, this is only the index of positions.

Examples
--------
>>> text = '[system]\\nA = [[1, 0],\\n     [0, 1]]\\n[inputs]\\nmodes = { a = [1], b = [2] }\\n'
>>> pos = key_positions(text)
>>> pos["system.A"], pos["inputs.modes.b"]
((2, 1), (5, 20))
"""

from __future__ import annotations

import re

__all__ = ["key_positions"]

_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _read_key(text: str, i: int) -> tuple[list[str], int]:
    """Read a (dotted, possibly quoted) key starting at ``i``; return parts and end."""
    parts: list[str] = []
    n = len(text)
    while i < n:
        while i < n and text[i] in " \t":
            i += 1
        if i < n and text[i] in "\"'":
            q = text[i]
            j = i + 1
            while j < n and text[j] != q and text[j] != "\n":
                j += 2 if (q == '"' and text[j] == "\\") else 1
            parts.append(text[i + 1 : j])
            i = j + 1
        else:
            m = _BARE.match(text, i)
            if not m:
                break
            parts.append(m.group(0))
            i = m.end()
        while i < n and text[i] in " \t":
            i += 1
        if i < n and text[i] == ".":
            i += 1
            continue
        break
    return parts, i


class _Scanner:
    def __init__(self, text: str) -> None:
        self.text = text
        self.pos: dict[str, tuple[int, int]] = {}
        self.line_starts = [0]
        for k, ch in enumerate(text):
            if ch == "\n":
                self.line_starts.append(k + 1)

    def where(self, i: int) -> tuple[int, int]:
        lo, hi = 0, len(self.line_starts) - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if self.line_starts[mid] <= i:
                lo = mid
            else:
                hi = mid - 1
        return lo + 1, i - self.line_starts[lo] + 1

    def record(self, path: list[str], i: int) -> None:
        key = ".".join(path)
        self.pos.setdefault(key, self.where(i))

    def skip_string(self, i: int) -> int:
        t = self.text
        if t.startswith('"""', i) or t.startswith("'''", i):
            end = t.find(t[i : i + 3], i + 3)
            return len(t) if end < 0 else end + 3
        q = t[i]
        j = i + 1
        while j < len(t) and t[j] != q and t[j] != "\n":
            j += 2 if (q == '"' and t[j] == "\\") else 1
        return j + 1

    def skip_value(self, i: int, prefix: list[str]) -> int:
        """Skip one value starting at ``i``; record keys of inline tables inside it."""
        t, n = self.text, len(self.text)
        depth = 0
        while i < n:
            ch = t[i]
            if ch in "\"'":
                i = self.skip_string(i)
                continue
            if ch == "#":
                while i < n and t[i] != "\n":
                    i += 1
                continue
            if ch in "[(":
                depth += 1
            elif ch in "])":
                depth -= 1
            elif ch == "{":
                i = self.inline_table(i + 1, prefix)
                continue
            elif ch == "\n" and depth <= 0:
                return i
            elif ch == "," and depth <= 0:
                return i
            elif ch == "}" and depth <= 0:
                return i
            i += 1
        return i

    def inline_table(self, i: int, prefix: list[str]) -> int:
        t, n = self.text, len(self.text)
        while i < n:
            while i < n and t[i] in " \t\n,":
                i += 1
            if i < n and t[i] == "}":
                return i + 1
            start = i
            parts, i = _read_key(t, i)
            if not parts:
                return i + 1
            self.record(prefix + parts, start)
            while i < n and t[i] in " \t":
                i += 1
            if i < n and t[i] == "=":
                i = self.skip_value(i + 1, prefix + parts)
        return i

    def scan(self) -> dict[str, tuple[int, int]]:
        t, n = self.text, len(self.text)
        table: list[str] = []
        i = 0
        while i < n:
            while i < n and t[i] in " \t\r\n":
                i += 1
            if i >= n:
                break
            if t[i] == "#":
                while i < n and t[i] != "\n":
                    i += 1
                continue
            if t[i] == "[":
                double = t.startswith("[[", i)
                start = i
                parts, i = _read_key(t, i + (2 if double else 1))
                table = parts
                self.record(table, start)
                while i < n and t[i] != "\n":
                    i += 1
                continue
            start = i
            parts, i = _read_key(t, i)
            if not parts:
                while i < n and t[i] != "\n":
                    i += 1
                continue
            self.record(table + parts, start)
            while i < n and t[i] in " \t":
                i += 1
            if i < n and t[i] == "=":
                i = self.skip_value(i + 1, table + parts)
        return self.pos


def key_positions(text: str) -> dict[str, tuple[int, int]]:
    """Return ``{dotted key path: (line, column)}`` for every key in a TOML text.

    Parameters
    ----------
    text : str
        TOML source.

    Returns
    -------
    dict of str to (int, int)
        1-based positions of the first character of each key (or table header).
    """
    return _Scanner(text).scan()
