"""``--help`` of the command and of every subcommand prints (argparse formats every help string)."""
import contextlib
import io

import pytest

from warp_filament.cli import main


@pytest.mark.parametrize("cmd", [[], ["run"], ["sweep"], ["map"], ["rerun"], ["plot"], ["summary"]])
def test_help_prints(cmd):
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as e:
        main([*cmd, "--help"])
    assert e.value.code == 0 and "usage: warp-filament" in out.getvalue()
