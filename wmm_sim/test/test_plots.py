"""Figures from a series dict, and bag -> series -> figures (plot_bag) on a sim-like bag."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import bag_synth  # noqa: E402

from wmm_control import topics as T  # noqa: E402
from wmm_sim.bag import BagReader  # noqa: E402
from wmm_sim.plot_bag import main as plot_bag_main, series_from_bag  # noqa: E402
from wmm_sim.plots import FIGURES, make_figures, missing_signals  # noqa: E402

ALL_FIGS = {'fig10_torch_path'} | {f.name for f in FIGURES}
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def series():
    from wmm_sim.closed_loop import run
    from wmm_sim.scenario import Scenario
    return run(Scenario(duration_s=4.0, control_rate_hz=50.0))


@pytest.fixture(scope='module')
def sim_bag(series, tmp_path_factory):
    return bag_synth.bag_from_series(series, tmp_path_factory.mktemp('plots') / 'simbag', t0_ns=3_000_000_000)


def _pngs(paths):
    for p in paths:
        assert p.read_bytes()[:8] == PNG_MAGIC and p.stat().st_size > 5_000, p


def test_make_figures_writes_every_figure(series, tmp_path):
    skipped = []
    files = make_figures(series, tmp_path, title='test run', on_skip=lambda f, m: skipped.append(f))
    assert {p.stem for p in files} == ALL_FIGS and not skipped
    _pngs(files)


def test_missing_signals_skip_only_their_figures(series, tmp_path):
    partial = {k: v[:50] for k, v in series.items() if k not in ('s1', 'X_R')}
    skipped = {}
    files = make_figures(partial, tmp_path, on_skip=lambda f, m: skipped.__setitem__(f, list(m)), dpi=40)
    assert skipped == {'fig10_torch_path': ['X_R'], 'fig14_sliding_surfaces': ['s1']}
    assert {p.stem for p in files} == ALL_FIGS - set(skipped)
    assert missing_signals({})['fig11_errors_e1_e3'] == ['t']


def test_series_from_bag_reproduces_the_run(series, sim_bag):
    got, notes = series_from_bag(BagReader(sim_bag))
    assert len(got['t']) == len(series['t']) and got['t'][0] == 0.0
    np.testing.assert_allclose(got['t'], series['t'] - series['t'][0], atol=1e-9)
    for k in ('e1', 'e2', 'e3', 'e1_true', 'th1', 'th2', 'th3', 'e4', 's2', 'tau_rw', 'w_lw', 'v_P', 'Phi_P'):
        np.testing.assert_allclose(got[k], series[k], atol=1e-12, err_msg=k)
    # derived: torch pose by FK and R = E + Rot(Phi_E) (e1, e2) agree with the plant's own
    for k in ('X_E', 'Y_E', 'Phi_E', 'X_R', 'Y_R'):
        np.testing.assert_allclose(got[k], series[k], atol=1e-9, err_msg=k)
    # v_E: central difference of the stamped poses vs the plant's per-step rates (noisy at 50 Hz
    # with quantised sensors): same mean welding speed once settled
    settled = got['t'] > 1.0
    assert abs(np.mean(got['v_E'][settled]) - np.mean(series['v_E'][settled])) < 3e-4
    assert abs(np.mean(got['v_E'][settled]) - 7.5e-3) < 1e-3


def test_plot_bag_main_writes_figures(sim_bag, tmp_path, capsys):
    assert plot_bag_main([str(sim_bag), '--out', str(tmp_path / 'figs')]) == 0
    files = sorted((tmp_path / 'figs').glob('*.png'))
    assert {p.stem for p in files} == ALL_FIGS
    _pngs(files)
    assert 'wrote 10 figure(s)' in capsys.readouterr().out


def test_plot_bag_partial_bag_says_what_is_skipped(tmp_path, capsys):
    bag = bag_synth.write_synthetic_bag(tmp_path / 'partial', 30, [T.TRACKING_ERROR], with_clock=False)
    assert plot_bag_main([str(bag), '--out', str(tmp_path / 'figs')]) == 0
    out = capsys.readouterr().out
    assert {p.stem for p in (tmp_path / 'figs').glob('*.png')} == {'fig11_errors_e1_e3', 'fig17_errors_e1_e3_run'}
    assert 'skipped fig13_joint_angles: the bag lacks th1, th2, th3' in out


def test_plot_bag_bad_bag_one_error_line(tmp_path, capsys):
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / 'bad_0.mcap').write_bytes(b'garbage' * 10)
    assert plot_bag_main([str(tmp_path / 'bad')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('plot_bag: error:')


def test_phase_spans_of_a_weld_cycle_series_and_none_without_it():
    import numpy as np
    from wmm_control.weld_cycle import PHASES
    from wmm_sim.plots import phase_spans
    t = np.arange(10) * 0.1
    idx = np.array([PHASES.index(p) for p in ('idle', 'idle', 'acquire', 'acquire', 'acquire', 'travel', 'travel',
                                              'arc_recovery', 'done', 'done')], float)
    spans = phase_spans({'t': t, 'phase_index': idx})
    assert [p for p, _, _ in spans] == ['acquire', 'travel', 'arc_recovery']
    assert spans[0][1:] == (0.2, pytest.approx(0.5)) and spans[1][1:] == (0.5, pytest.approx(0.7))
    assert phase_spans({'t': t}) == []


def test_a_weld_cycle_series_is_drawn_with_its_phases(tmp_path):
    import numpy as np
    from wmm_sim.plots import make_figures
    from wmm_sim.series import SIGNALS
    n = 50
    s = {k: np.zeros(n) for k in SIGNALS}
    s['t'] = np.arange(n) * 0.01
    s['phase_index'] = np.repeat([0.0, 2.0, 5.0, 9.0], [10, 10, 20, 10])
    written = make_figures(s, tmp_path, on_skip=lambda *a: None)
    assert any(p.name == 'fig16_torch_velocity.png' for p in written)
