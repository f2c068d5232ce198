"""RealtimeSettings: applied for a recording, restored afterwards, harmless when never applied."""

from __future__ import annotations

import gc
import sys

from recorder.runtime import RealtimeSettings


def test_apply_then_restore() -> None:
    before = sys.getswitchinterval()
    garbage = [[i] for i in range(10_000)]  # objects that exist when the recording starts
    settings = RealtimeSettings(switch_interval_s=0.0005, freeze_gc=True)
    try:
        settings.apply()
        settings.apply()  # idempotent
        assert sys.getswitchinterval() == 0.0005
        assert gc.get_freeze_count() >= len(garbage)
    finally:
        settings.restore()
    assert sys.getswitchinterval() == before and gc.get_freeze_count() == 0
    settings.restore()  # again: nothing to undo
    assert sys.getswitchinterval() == before


def test_nothing_changes_when_disabled_or_never_applied() -> None:
    before = sys.getswitchinterval()
    RealtimeSettings(switch_interval_s=0.001, freeze_gc=True).restore()
    settings = RealtimeSettings(switch_interval_s=None, freeze_gc=False)
    settings.apply()
    assert sys.getswitchinterval() == before and gc.get_freeze_count() == 0
    settings.restore()
    assert sys.getswitchinterval() == before


def test_nested_users_restore_only_when_the_last_one_ends() -> None:
    before = sys.getswitchinterval()
    outer = RealtimeSettings(switch_interval_s=0.001, freeze_gc=True)
    inner = RealtimeSettings(switch_interval_s=0.0005, freeze_gc=True)
    outer.apply()
    inner.apply()
    assert sys.getswitchinterval() == 0.0005  # the finest asked for
    inner.restore()
    assert gc.get_freeze_count() > 0 and sys.getswitchinterval() == 0.0005  # outer still running
    outer.restore()
    assert gc.get_freeze_count() == 0 and sys.getswitchinterval() == before
