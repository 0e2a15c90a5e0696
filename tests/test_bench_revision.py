"""bench_common's helpers for running another revision beside this tree (bench_against,
bench_lockstep_against): which interface changes old code survives, and the entry-point shim."""
import importlib
import sys
import types
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / 'bench'
sys.path.insert(0, str(BENCH))
import bench_common as bc  # noqa: E402

OLD = """# encoders
std_msgs/Header header
uint32 sequence      # board counter
int64 right_ticks
"""


def test_appended_fields_and_new_interfaces_keep_old_code_working():
    new = OLD + '\nbool valid   # added later\n'
    assert bc.interfaces_extend({'msg/E.msg': OLD}, {'msg/E.msg': new, 'msg/W.msg': 'bool x\n'}) == []
    # comments and spacing are not fields
    assert bc.interfaces_extend({'msg/E.msg': OLD}, {'msg/E.msg': OLD.replace('uint32 sequence ', 'uint32  sequence')
                                                     .replace('# board counter', '')}) == []


@pytest.mark.parametrize('new', [
    OLD.replace('int64 right_ticks', 'int32 right_ticks'),              # retyped
    OLD.replace('right_ticks', 'ticks_right'),                          # renamed
    OLD.replace('uint32 sequence      # board counter\n', ''),          # removed
    'bool valid\n' + OLD,                                               # inserted before old fields
], ids=['retyped', 'renamed', 'removed', 'inserted'])
def test_changed_fields_are_refused(new):
    problems = bc.interfaces_extend({'msg/E.msg': OLD}, {'msg/E.msg': new})
    assert problems == ['msg/E.msg: fields differ (old code may only meet fields appended after its own)']


def test_a_vanished_interface_is_refused():
    assert bc.interfaces_extend({'msg/E.msg': OLD}, {}) == ['msg/E.msg: not in the workspace']


def test_the_shim_calls_each_console_scripts_main(monkeypatch):
    setup = """entry_points={'console_scripts': [
            'sim = fake_pkg.nodes.sim_node:main',
            'run_sim = fake_pkg.run_sim:run',
        ]}"""
    calls = []
    for mod, fn in (('fake_pkg.nodes.sim_node', 'main'), ('fake_pkg.run_sim', 'run')):
        m = types.ModuleType(mod)
        setattr(m, fn, lambda mod=mod: calls.append(mod) or 7)
        monkeypatch.setitem(sys.modules, mod, m)
    shim = types.ModuleType('fake_pkg.entry_points')
    exec(compile(bc.entry_point_shim(setup), 'entry_points.py', 'exec'), shim.__dict__)
    assert shim.sim() == 7 and shim.run_sim() == 7
    assert calls == ['fake_pkg.nodes.sim_node', 'fake_pkg.run_sim']
    with pytest.raises(ValueError):
        bc.entry_point_shim('no scripts here')


def test_this_trees_setup_files_give_a_shim_for_every_installed_executable():
    """The shim reads the same console_scripts lines the packages declare (the revision's are older
    versions of these files): every script of this tree appears as a function."""
    repo = BENCH.parent
    for pkg in bc.PACKAGES:
        shim = types.ModuleType(f'{pkg}.entry_points_shim')
        exec(compile(bc.entry_point_shim((repo / pkg / 'setup.py').read_text()), 'shim.py', 'exec'), shim.__dict__)
        real = importlib.import_module(f'{pkg}.entry_points')
        scripts = {n for n in vars(real) if not n.startswith('_') and callable(getattr(real, n))} - {'entry'}
        assert scripts <= set(vars(shim)), (pkg, scripts - set(vars(shim)))
