"""Every executable the packages install is in the README's Nodes table (what `ros2 run` offers)."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_console_script_is_in_the_nodes_table():
    readme = (ROOT / 'README.md').read_text()
    table = readme.split('## Nodes', 1)[1].split('\n## ', 1)[0]
    rows = [r for r in table.splitlines() if r.startswith('| `')]
    missing = []
    for pkg in ('wmm_control', 'wmm_drivers', 'wmm_sim'):
        scripts = re.findall(r"'(\w+) = [\w.]+:\w+'", (ROOT / pkg / 'setup.py').read_text())
        assert scripts, pkg
        mine = [r.split('|')[1] for r in rows if r.split('|')[1].strip().startswith(f'`{pkg} ')]
        listed = set(re.findall(r'`(?:' + pkg + r' )?(\w+)`', ' '.join(mine)))
        missing += [f'{pkg} {s}' for s in scripts if s not in listed]
    assert not missing, f'not in the README Nodes table: {missing}'


def test_every_make_sim_option_is_in_the_readme():
    """`make sim ARGS="..."` lists run_sim's options: each one its parser has (help aside)."""
    from wmm_sim.run_sim import build_parser
    readme = (ROOT / 'README.md').read_text()
    para = readme.split('`make sim ARGS="..."` takes', 1)[1].split('\n\n', 1)[0]
    opts = [o for a in build_parser()._actions for o in a.option_strings if o.startswith('--') and o != '--help']
    assert len(opts) > 15, opts
    missing = [o for o in opts if f'`{o}' not in para and f'[{o}' not in para]
    assert not missing, f'run_sim options missing from the README\'s make sim paragraph: {missing}'
