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
