"""`cooptrack selfcheck` and `cooptrack dialect`."""

import importlib.util

from tools import cli


def test_selfcheck_passes(capsys):
    assert cli.main(["selfcheck"]) == cli.EXIT_OK
    out = capsys.readouterr().out
    assert "selfcheck: 17 passed, 0 failed" in out
    assert out.count(" ok") == 17


def test_dialect_installs_an_importable_module(tmp_path, capsys):
    assert cli.main(["dialect", "--target-dir", str(tmp_path)]) == cli.EXIT_OK
    installed = tmp_path / "cooptrack.py"
    assert installed.is_file()
    assert str(installed) in capsys.readouterr().out
    spec = importlib.util.spec_from_file_location("cooptrack_installed_copy", installed)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.MAVLINK_MSG_ID_TARGET_ESTIMATE == 61001
