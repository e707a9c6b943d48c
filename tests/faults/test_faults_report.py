"""The report page: user text is never expanded as a template placeholder, and no name can close or comment
out a ``<script>`` block."""

from __future__ import annotations

import html.parser
import json
import re
import shutil

import pytest

from spherofuse.viz.report import script_safe_json


class _Scripts(html.parser.HTMLParser):
    """The text of every <script> element, as a browser's tokenizer splits it."""

    def __init__(self):
        super().__init__()
        self.scripts: list[tuple[dict, str]] = []
        self._in = None

    def handle_starttag(self, tag, attrs):
        if tag == "script":
            self._in = (dict(attrs), [])

    def handle_data(self, data):
        if self._in is not None:
            self._in[1].append(data)

    def handle_endtag(self, tag):
        if tag == "script" and self._in is not None:
            self.scripts.append((self._in[0], "".join(self._in[1])))
            self._in = None


@pytest.mark.parametrize("placeholder", ["{{JS}}", "{{DATA}}", "{{CSS}}", "{{SECTIONS}}", "{{TITLE}}"])
def test_placeholders_in_user_text_are_not_expanded(verb, synthetic_run, tmp_path, placeholder):
    run = tmp_path / "run"
    shutil.copytree(synthetic_run, run)
    text = (run / "scenario.toml").read_text()
    sizes = {}
    for said in ("plain words", placeholder):
        (run / "scenario.toml").write_text(f'description = "see {said} here"\n' + text)
        out = tmp_path / "r.html"
        assert verb(["report", run, "--out", out, "-q", "--force"])[0] == 0
        page = out.read_text(encoding="utf-8")
        assert f"see {said} here" in page  # shown literally where the user wrote it
        sizes[said] = len(page) - page.count(said) * len(said)
    # nothing else changed: had the placeholder been expanded, the script or the data would be in twice
    assert abs(sizes["plain words"] - sizes[placeholder]) < 200


@pytest.mark.parametrize("name", ["r<!--<script>", "r<script>alert(1)<!--", "r-->x", "r&amp;"])
def test_run_folder_names_cannot_break_the_script_block(verb, synthetic_run, tmp_path, name):
    run = tmp_path / name
    shutil.copytree(synthetic_run, run)
    out = tmp_path / "r.html"
    assert verb(["report", run, "--out", out, "-q"])[0] == 0
    page = out.read_text(encoding="utf-8")
    parser = _Scripts()
    parser.feed(page)
    data = [text for attrs, text in parser.scripts if attrs.get("id") == "sf-data"]
    assert len(data) == 1
    assert "<" not in data[0] and ">" not in data[0]
    assert json.loads(data[0])["title"] == name  # the JSON still holds the exact name
    assert "<script>alert(1)" not in page


def test_script_safe_json_round_trips():
    obj = {"a": "</script><!-- \u2028 & >", "b": [1.5, None]}
    text = script_safe_json(obj)
    assert not re.search(r"[<>&\u2028]", text) and json.loads(text) == obj
