"""The console scripts' entry points: a Ctrl-C while the CLI modules import ends
with one line and exit 130, like a Ctrl-C during a command; otherwise they are
the CLIs' own main()."""
import importlib
import json
import sys

import pytest


class _InterruptImport:
    """A meta-path finder that raises KeyboardInterrupt when `name` is imported,
    as a Ctrl-C in the middle of that import would."""

    def __init__(self, name):
        self.name = name

    def find_spec(self, fullname, path=None, target=None):
        if fullname == self.name:
            raise KeyboardInterrupt
        return None


@pytest.mark.parametrize("entry, cli, line", [
    ("stilldeck._entry", "stilldeck.cli", "stilldeck: interrupted"),
    ("stilldeck_emu._entry", "stilldeck_emu.cli", "stilldeck-emu: interrupted"),
])
@pytest.mark.parametrize("as_json", [False, True])
def test_ctrl_c_during_import_is_exit_130_and_one_line(monkeypatch, capsys, entry, cli, line, as_json):
    mod = importlib.import_module(entry)
    monkeypatch.delitem(sys.modules, cli, raising=False)
    monkeypatch.setattr(sys, "meta_path", [_InterruptImport(cli)] + sys.meta_path)
    monkeypatch.setattr(sys, "argv", [entry, "scan"] + (["--json"] if as_json else []))
    assert mod.main() == 130
    out, err = capsys.readouterr()
    assert err.strip() == line
    if as_json and entry.startswith("stilldeck."):
        assert json.loads(out)["error"]["kind"] == "interrupted"
    else:
        assert out == ""


def test_entry_points_run_the_cli(monkeypatch, capsys):
    from stilldeck import _entry as host_entry
    from stilldeck_emu import _entry as emu_entry
    monkeypatch.setattr(sys, "argv", ["stilldeck", "--version"])
    assert host_entry.main() == 0
    monkeypatch.setattr(sys, "argv", ["stilldeck-emu", "--help"])
    with pytest.raises(SystemExit) as e:
        emu_entry.main()
    assert e.value.code == 0
    assert "stilldeck-emu" in capsys.readouterr().out
