"""`essg reproduce`: the shipped recipe names what the README shows, and `--quick` runs the whole chain,
resumes after being killed at any point, and compares every table with the README's figures."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from essg_bringup.reproduce import Recipe, comparison, default_readme, default_recipe, readme_table, readme_value

README = default_readme()


def test_every_table_row_of_the_shipped_recipe_is_a_row_of_the_readme():
    recipe = Recipe.load(default_recipe())
    text = README.read_text()
    assert len(recipe.tables) >= 8 and len(recipe.stages) >= 15
    for table in recipe.tables:
        rows = readme_table(text, table['readme'])
        missing = [label for label in table['rows'] if label not in rows]
        assert not missing, f'{table["name"]}: README "{table["readme"]}" has no row {missing}'
        # every column of the recipe is a number of the README in at least one of its rows
        for column, index in table['columns'].items():
            assert any(readme_value(rows[label], index) is not None for label in table['rows']), (table['name'],
                                                                                                   column)
    # the policies of the tables are trained by the recipe's stages (or are baselines without training)
    trained = {f'{s["variant"]}:{(s.get("tag") or ("dagger" if s.get("dagger_rounds") else "il")) if s["il"] else ""}'
               for s in recipe.stages if s['run'] == 'policy'}
    assert 'lssg_gssg:dagger' in trained and 'lstm_act_pose:il' in trained


def test_a_table_shows_the_new_figure_the_readme_one_and_the_difference():
    rows = readme_table(README.read_text(), 'Table 1')
    table = {'columns': {'NoS': 1, 'F1_node': 4}, 'rows': {'Random': 'random', 'LSTM+Act+Pose': 'lstm_act_pose'}}
    ref_nos, ref_f1 = readme_value(rows['Random'], 1), readme_value(rows['Random'], 4)
    md = comparison(table, {'random': {'NoS': ref_nos + 1.0, 'F1_node': ref_f1 - 0.02}}, rows)
    line = next(x for x in md.splitlines() if x.startswith('| Random |'))
    assert f'({ref_nos:.1f}, +1.0)' in line and f'({ref_f1:.3f}, -0.020)' in line
    assert 'not run' in next(x for x in md.splitlines() if x.startswith('| LSTM+Act+Pose |'))


def _reproduce(data, *extra, timeout=900):
    return subprocess.run([sys.executable, '-m', 'essg_bringup.cli', 'reproduce', '--quick', '--data', str(data),
                           *extra], capture_output=True, text=True, timeout=timeout)


@pytest.mark.timeout(1500)
def test_reproduce_quick_runs_the_whole_chain_and_resumes_after_a_kill(tmp_path, monkeypatch):
    monkeypatch.setenv('ESSG_HOUSES_DIR', str(tmp_path / 'houses'))   # the quick house, not in the user's cache
    recipe = Recipe.load(default_recipe(), quick=True)
    data = tmp_path / 'data'
    # killed part-way (wherever that is: a stage, a scene, an epoch), then run again to the end
    proc = subprocess.Popen([sys.executable, '-m', 'essg_bringup.cli', 'reproduce', '--quick', '--data', str(data)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    time.sleep(35)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()
    first = json.loads((data / 'reproduce' / 'state.json').read_text()) if (data / 'reproduce' /
                                                                             'state.json').is_file() else {}
    assert len(first) < len(recipe.names())
    done = _reproduce(data)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    state = json.loads((data / 'reproduce' / 'state.json').read_text())
    assert list(state) == list(first) + [n for n in recipe.names() if n not in first]
    for name in first:                                   # what was done before the kill is not done again
        assert f'[reproduce] {name}: done' in done.stdout
    # every stage left its outputs and its log; every table its CSV and its comparison with the README
    models = data / 'models'
    assert (models / 'policy_lssg_gssg_dagger_rl.pt').is_file() and (models / 'sggen_segments.npz').is_file()
    assert all((models / f'policy_{name}.pt').is_file() for name in ('lstm_act_pose_dagger', 'lssg_gssg_dagger5_rl'))
    assert [p.name for p in (tmp_path / 'houses').glob('*.json')] == [f'{recipe.scenes["test_houses"][0]}.json']
    test_scene = recipe.scenes['test'][0]
    assert (data / 'cache' / test_scene / 'nodes_sggen.npz').is_file()
    from essg_graph.node_verifier import NodeVerifier
    assert NodeVerifier.load(models / 'node_verifier_segments.npz').detector == 'sggen'   # the verifier stage
    assert all((data / 'reproduce' / 'logs' / f'{n}.log').is_file() for n in recipe.names())
    for table in recipe.tables:
        md = (data / 'reproduce' / 'tables' / f'{table["name"]}.md').read_text()
        assert all(f'| {label} |' in md for label in table['rows'])
        assert '(' in md and 'not run' not in md         # each figure beside the README's
    assert (data / 'reproduce' / 'tables' / 'budgets.png').stat().st_size > 10_000

    again = _reproduce(data)                              # all done: nothing runs
    assert again.returncode == 0 and again.stdout.count(': done (') == len(recipe.names())
    one = _reproduce(data, '--only', 'table2')          # one table again
    assert one.returncode == 0 and '[reproduce] table2 ...' in one.stdout and 'cache ...' not in one.stdout
    bad = _reproduce(data, '--only', 'table9')
    assert bad.returncode == 1 and 'no stage or table table9' in bad.stderr
