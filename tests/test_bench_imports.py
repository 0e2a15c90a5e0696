"""The bench scripts import each other without a circle (they share bench_common instead)."""
import ast
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / 'bench'


def bench_imports():
    """{script stem: set of bench script stems it imports} (static: every import statement)."""
    stems = {p.stem for p in BENCH.glob('*.py')}
    graph = {}
    for p in BENCH.glob('*.py'):
        deps = set()
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name in stems}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module in stems:
                deps.add(node.module)
        graph[p.stem] = deps
    return graph


def find_cycle(graph):
    """One import cycle as a list of stems, or None."""
    state = {}

    def visit(n, path):
        state[n] = 'open'
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 'open':
                return path[path.index(d):] + [d]
            if d not in state:
                found = visit(d, path + [d])
                if found:
                    return found
        state[n] = 'done'
        return None
    for n in sorted(graph):
        if n not in state:
            found = visit(n, [n])
            if found:
                return found
    return None


def test_find_cycle_sees_a_circle():
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b'}, 'b': set(), 'c': {'a', 'b'}}) is None


def test_bench_scripts_import_no_circle():
    graph = bench_imports()
    assert 'bench_common' in graph and graph['bench_common'] == set()
    assert find_cycle(graph) is None, f'bench import circle: {" -> ".join(find_cycle(graph))}'
