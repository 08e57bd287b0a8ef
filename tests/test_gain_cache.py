"""The LQR gain table: designed once, kept on disk, read back bit for bit (docs/model.md §4)."""

import numpy as np
import pytest

from benchmarks import controller as ctl
from benchmarks.controller import GainTable, TrackingController, lqr_gains
from plant import RobotParams

PARAMS = RobotParams()


def _no_design(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("designed again although the gains are on disk")

    monkeypatch.setattr(ctl, "_lqr_gains_shared", forbidden)


def test_designs_are_written_and_read_back_bit_for_bit(tmp_path, monkeypatch):
    table = GainTable(PARAMS, 0.05, tmp_path)
    kp, kd = table.get(120)  # 6.00 kg
    fresh = lqr_gains(6.0, PARAMS)
    np.testing.assert_array_equal(kp, fresh[0])
    np.testing.assert_array_equal(kd, fresh[1])
    assert table.path is not None and table.path.parent == tmp_path and table.path.exists()
    assert [p.name for p in tmp_path.iterdir()] == [table.path.name]  # no temporary left
    _no_design(monkeypatch)
    again = GainTable(PARAMS, 0.05, tmp_path)  # a new process reads the file
    a, b = again.get(120)
    np.testing.assert_array_equal(a, kp)
    np.testing.assert_array_equal(b, kd)
    assert a.dtype == np.float64 and not a.flags.writeable and not b.flags.writeable


def test_the_file_is_keyed_by_parameters_and_grid(tmp_path):
    base = GainTable(PARAMS, 0.05, tmp_path).path
    assert GainTable(PARAMS, 0.05, tmp_path).path == base
    assert GainTable(PARAMS, 0.1, tmp_path).path != base
    assert GainTable(RobotParams(l=0.45), 0.05, tmp_path).path != base


def test_two_tables_merge_their_designs(tmp_path, monkeypatch):
    one, two = GainTable(PARAMS, 0.05, tmp_path), GainTable(PARAMS, 0.05, tmp_path)
    one.get(100)
    two.get(140)  # merges what `one` wrote before it replaces the file
    _no_design(monkeypatch)
    three = GainTable(PARAMS, 0.05, tmp_path)
    three.get(100)
    three.get(140)


def test_an_unreadable_file_is_designed_afresh_and_replaced(tmp_path):
    path = GainTable(PARAMS, 0.05, tmp_path).path
    path.write_bytes(b"not an npz file")
    table = GainTable(PARAMS, 0.05, tmp_path)
    kp, _ = table.get(120)
    np.testing.assert_array_equal(kp, lqr_gains(6.0, PARAMS)[0])
    assert GainTable(PARAMS, 0.05, tmp_path).get(120)[0].tolist() == kp.tolist()


def test_no_folder_keeps_the_designs_in_memory(tmp_path):
    table = GainTable(PARAMS, 0.05, None)
    assert table.path is None
    assert table.get(120) is table.get(120)


@pytest.mark.parametrize("value", ["0", "no"])
def test_the_environment_turns_the_disk_cache_off(monkeypatch, value):
    monkeypatch.setenv(ctl.GAIN_CACHE_ENV, value)
    ctl._gain_cache_folder.cache_clear()
    try:
        assert ctl._gain_cache_folder() is None
    finally:
        monkeypatch.delenv(ctl.GAIN_CACHE_ENV)
        ctl._gain_cache_folder.cache_clear()
    assert ctl._gain_cache_folder() is not None


def test_controllers_of_one_robot_and_grid_share_one_table():
    a, b = TrackingController(PARAMS), TrackingController(PARAMS)
    assert a._table is b._table
    assert TrackingController(PARAMS, mass_grid=0.1)._table is not a._table
    assert TrackingController(PARAMS, "isotropic")._table is None


def test_packed_for_key_packs_the_table_gains():
    ctrl = TrackingController(PARAMS, torque_limit=7.0)
    c = ctrl.packed_for_key(120)
    assert ctrl.packed_for_key(120) is c
    np.testing.assert_array_equal(ctl.CONTROL_PACK.view(c, "kp"), ctrl.gains_at(6.0)[0])
    assert ctl.CONTROL_PACK.view(c, "u_max")[0] == 7.0
