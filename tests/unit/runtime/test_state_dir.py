"""Where what outlives a process is kept (services.common.state_dir): configured, run folder,
else a private per-stack folder in the temp folder (issue 14 item 4: a sim without a run folder
used to start again at sim time 0 with its estop latch gone)."""

from __future__ import annotations

import os
import tempfile

from services.common.state_dir import default_state_dir, resolve_state_dir


def test_the_order_configured_run_folder_default(tmp_path, monkeypatch):
    monkeypatch.setenv("ELLE_RUN_DIR", str(tmp_path / "run"))
    assert resolve_state_dir(str(tmp_path / "cfg"), "elle", ["tcp/127.0.0.1:7447"]) == tmp_path / "cfg"
    assert resolve_state_dir("", "elle", ["tcp/127.0.0.1:7447"]) == tmp_path / "run"
    monkeypatch.setenv("ELLE_RUN_DIR", "")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    d = resolve_state_dir("", "elle", ["tcp/127.0.0.1:7447"])
    assert d == default_state_dir("elle", ["tcp/127.0.0.1:7447"]) and d.is_dir() and d.is_relative_to(tmp_path)
    assert oct(d.stat().st_mode & 0o777) == oct(0o700)


def test_one_folder_per_namespace_and_router(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    a = default_state_dir("elle", ["tcp/127.0.0.1:7447"])
    assert a == default_state_dir("elle", ["tcp/127.0.0.1:7447"])
    assert a != default_state_dir("other", ["tcp/127.0.0.1:7447"])
    assert a != default_state_dir("elle", ["tcp/127.0.0.1:7448"])
    assert default_state_dir("elle", ["b", "a"]) == default_state_dir("elle", ["a", "b"])


def test_a_folder_others_may_write_is_not_used(tmp_path, monkeypatch):
    """Its files could forge a clock promise or delete a latch: nothing is persisted instead."""
    monkeypatch.setenv("ELLE_RUN_DIR", "")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    d = default_state_dir("elle", ["tcp/127.0.0.1:7447"])
    d.mkdir(parents=True)
    os.chmod(d, 0o777)
    assert resolve_state_dir("", "elle", ["tcp/127.0.0.1:7447"]) is None
