"""CLI helpers shared by the test files that drive `subcontact.cli.main` in-process."""

from __future__ import annotations

from subcontact import cli


def run_cli(capsys, argv):
    """(exit status, stdout, stderr) of one in-process CLI call."""
    try:
        rc = cli.main(argv)
    except SystemExit as exc:
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def one_line(err: str) -> str:
    """The single 'subcontact: error:' line of stderr (and no traceback)."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("subcontact: error:")]
    assert len(lines) == 1, err
    return lines[0]
