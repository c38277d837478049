"""The README's results table and docs/results.md, generated from the pages the benchmarks build from the
committed records (each page's table and its Code: line).

  python benchmarks/summary.py           # rewrite the README's block and docs/results.md
  python benchmarks/summary.py --check   # exit 1 where either differs from what the pages give
"""

import argparse
import json
import os
import re
import sys

# bench/ is the repository's, not the installed package's: the scripts find it beside them.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench.common import ROOT, fmt, script

BEGIN = '<!-- results: made by `python benchmarks/summary.py` from the committed records; do not edit -->'
END = '<!-- /results -->'
README = os.path.join(ROOT, 'README.md')
RESULTS = os.path.join(ROOT, 'docs', 'results.md')
DOCS = os.path.join(ROOT, 'docs')
# The family agent's held-out bodies that its median scores: the four shipped hard bodies and the drawn ones.
HARD = ('soft_body', 'heavy_body', 'sticky_ground', 'stiff_body')
# docs/results.md's sections, in order: (title, page, what it measures).
SECTIONS = (
  ('The README run', 'results-readme.md', "the README's main command from a fresh clone, timed"),
  ('Every body from scratch', 'results-bodies.md', 'the `cpu` preset trained from scratch on every shipped body'),
  (
    'The learners on equal terms',
    'results-compare-equal.md',
    'the agent beside SAC, TQC, CrossQ, PPO and DreamerV3 through one protocol',
  ),
  ('The family agent', 'results-adaptive.md', 'the `family` preset zero-shot on held-out bodies'),
  ('The physical latent', 'results-latent.md', 'the grounded block beside the plain model'),
  ('The schedule limit', 'results-limits.md', 'the yardstick against stronger and independent searches'),
  ('Ablation', 'results-ablation.md', "the paper's agent as written against the project's, one switch at a time"),
  ('The peers tuned', 'results-peers.md', "each model-free peer's sweep"),
)


def _json(name):
  with open(os.path.join(DOCS, name)) as f:
    return json.load(f)


def _readme_records():
  folder = os.path.join(DOCS, 'results', 'readme')
  recs = []
  for f in sorted(os.listdir(folder)):
    with open(os.path.join(folder, f)) as fh:
      recs.append(json.load(fh))
  return sorted(recs, key=lambda r: r['made'])


def _x(r):
  return '–' if r is None else f'{r:.2f}x'


def readme_rows():
  """(what, result, page) rows of the README's table."""
  rows = []
  recs = _readme_records()
  last = recs[-1]
  from pipeline import references
  from pipeline.config import make_config

  now = references.limit_s(make_config('cpu'), compute=False)  # every README record is the default body's
  ratios = [r['time_to_goal_s'] / now for r in recs]
  rows.append(
    (
      f'The README command, fresh clone ({len(recs)} runs)',
      f'{last["time_to_goal_s"]:.2f} s to the 0.5 m goal in its last run = {_x(ratios[-1])} the limit '
      f'({min(ratios):.2f}-{max(ratios):.2f}x over the runs); {last["total_s"] / 60:.1f} min in all at '
      f'{last["mj_steps_per_s"]:,.0f} mj_step/s',
      'results-readme.md',
    )
  )
  bodies = {r['body']: r for r in _json('results-bodies.json')}
  d = bodies['default']
  rows.append(
    (
      f'Default body from scratch ({d["seeds"]} seeds)',
      f'{d["time_to_goal_s"]:.2f} s = {_x(d["limit_ratio"])} the limit (worst seed {_x(d["worst_limit_ratio"])}); '
      f'first within 1.5x at {fmt(d["env_steps_to_1.5x"], 0)} env steps',
      'results-bodies.md',
    )
  )
  others = [r for b, r in bodies.items() if b != 'default']
  rs = sorted(others, key=lambda r: r['limit_ratio'])
  rows.append(
    (
      f'The other {len(others)} shipped bodies from scratch ({min(r["seeds"] for r in others)} seeds each)',
      f'{_x(rs[0]["limit_ratio"])} ({rs[0]["body"]}) to {_x(rs[-1]["limit_ratio"])} ({rs[-1]["body"]}) the limit',
      'results-bodies.md',
    )
  )
  eq = [r for r in _json('results-compare-equal.json') if r['body'] == 'default']
  agent = next(r for r in eq if r['method'] == 'agent')
  peers = sorted(
    (r for r in eq if r['method'] in ('sac', 'tqc', 'crossq', 'ppo', 'dreamerv3') and r['limit_ratio']),
    key=lambda r: r['limit_ratio'],
  )
  steps = lambda r: ' (within 1.5x / 1.25x of the limit at {} / {} env steps)'.format(
    *(fmt(r.get(k), 0) for k in ('env_steps_to_within_limit', 'env_steps_to_close_to_limit'))
  )
  dv3_steps = script('compare').DREAMERV3_ENV_STEPS
  budget = lambda r: (
    f' ({r["seeds"]} seed{"s" * (r["seeds"] > 1)} of {dv3_steps:,} env steps'
    + ('' if r.get('env_steps_to_within_limit') else ', none within 1.5x of the limit')
    + ')'
    if r['method'] == 'dreamerv3'
    else ''
  )
  peer_text = ', '.join(
    f'{r["method"]} {_x(r["limit_ratio"])}' + (steps(r) if r.get('env_steps_to_within_limit') else '') + budget(r)
    for r in peers
  )
  rows.append(
    (
      f'Peers on equal terms, default body ({agent["seeds"]} seeds each unless said)',
      f'agent {_x(agent["limit_ratio"])}{steps(agent)}; {peer_text}',
      'results-compare-equal.md',
    )
  )
  page = _json('results-adaptive.json')
  fam = {r['body']: r for r in page if 'body' in r}
  summ = next(r['summary'] for r in page if 'summary' in r)
  worst = max((r for b, r in fam.items() if b in HARD or b.startswith('drawn')), key=lambda r: r['limit_ratio'])
  rows.append(
    (
      f'Family agent (`--preset family`) zero-shot, {summ["bodies"]} held-out bodies ({summ["train_seeds"]} seeds)',
      f'median {_x(summ["median_limit_ratio"])} the limit, the default body {_x(summ["default_limit_ratio"])}, '
      f'worst {worst["body"]} {_x(summ["worst_limit_ratio"])}',
      'results-adaptive.md',
    )
  )
  lat = _json('results-latent.json')
  plain = lat[0]
  grounded = next(r for r in reversed(lat) if r['latent_seeds'])  # the last variant measured
  rows.append(
    (
      f'Physical latent, default body ({grounded["latent_seeds"]} seeds)',
      f's1 {100 * grounded["com_residual_m"]:.1f} cm from the centre of mass (plain model '
      f'{100 * plain["com_residual_m"]:.1f} cm); forecast {100 * grounded["com_error_1s_m"]:.1f} cm off at 1 s '
      f'({100 * plain["com_error_1s_m"]:.1f} cm); speed {_x(grounded["limit_ratio"])} the limit '
      f'({_x(plain["limit_ratio"])})',
      'results-latent.md',
    )
  )
  return rows


def freshness(page):
  """How many of a page's records this checkout's code made, from its Code: line: '' when all of them, else
  ' (K of N records this code's; the rest from earlier commits)'."""
  code = page_parts(page)[2] or ''
  m = re.match(r'Code: (\d+) of (\d+) records', code)
  return f" ({m[1]} of {m[2]} records this code's; the rest from earlier commits)" if m else ''


def readme_block():
  lines = [BEGIN, '', '| | result | page |', '|---|---|---|']
  lines += [
    f'| {what} | {result} | [`docs/{page}`](docs/{page}){freshness(page)} |' for what, result, page in readme_rows()
  ]
  return '\n'.join([*lines, '', END])


def page_parts(name):
  """(Made-by command, first table, Code: line) of a record-made page."""
  with open(os.path.join(DOCS, name)) as f:
    text = f.read()
  made = re.search(r'Made by `([^`]+)`', text)
  lines = text.splitlines()
  start = next(i for i, line in enumerate(lines) if line.startswith('|'))
  end = next((i for i in range(start, len(lines)) if not lines[i].startswith('|')), len(lines))
  code = next((line for line in lines if line.startswith('Code:')), None)
  return made.group(1) if made else None, lines[start:end], code


def results_page():
  out = [
    '# Measured results',
    '',
    'Generated by `python benchmarks/summary.py` from the pages the benchmarks build from the committed records',
    '(`docs/results/`); each section is its page\'s table, the command that made it, and its "Code:" line, which',
    "says how many of its records this checkout's code made. All on this project's 2-core CPU machine (no GPU),",
    "Python 3.11, torch 2.13.0 CPU. Earlier versions' figures: `docs/history.md`. `python benchmarks/results.py",
    "--plan` lists the records this checkout's code did not make; `python benchmarks/results.py` reruns them.",
  ]
  for title, page, what in SECTIONS:
    if not os.path.isfile(os.path.join(DOCS, page)):
      continue
    made, table, code = page_parts(page)
    out += [
      '',
      f'## {title}',
      '',
      f'{what.capitalize()}: [`docs/{page}`]({page})' + (f', made by `{made}`.' if made else '.'),
    ]
    out += ['', *table]
    if code:
      out += ['', code]
  out += [
    '',
    '## The family recipes measured',
    '',
    'Each row one recipe for the family agent, trained on `assets/families/crawler2.json` unless it says, and',
    'measured zero-shot on the same 12 held-out bodies as `docs/results-adaptive.md`; the `family` preset is the',
    "row `train_goal=0.5 iterations=160 body_id=1 teacher_episodes=0.25`. A row's command is in",
    '`docs/results/recipes.json`; ideas it names that the code no longer has: `docs/history.md`.',
    '',
    *recipes_table(),
  ]
  return '\n'.join(out) + '\n'


def recipes_table():
  """One row per family recipe measured (docs/results/recipes.json, each recipe's page made from its records
  before version 1.0 folded them into this table): the median over the 12 held-out bodies, the default body,
  the worst body, each / its limit."""
  with open(os.path.join(DOCS, 'results', 'recipes.json')) as f:
    recipes = json.load(f)
  lines = [
    '| recipe (`--preset cpu` and) | seeds | median / limit (12 bodies) | default / limit | worst body / limit | '
    'training (s, median seed) | records |',
    '|---|---|---|---|---|---|---|',
  ]
  for r in recipes:
    rows = {b['body']: b for b in r['bodies'] if 'body' in b}
    summ = next(b['summary'] for b in r['bodies'] if 'summary' in b)
    scored = [b for name, b in rows.items() if name in HARD or name.startswith('drawn')]
    worst = max(scored, key=lambda b: b['limit_ratio'] or float('inf'))
    over = f'`{" ".join(r["overrides"])}`' if r['overrides'] else '(none)'
    if r['family'] != 'assets/families/crawler2.json':
      over = f'{over}, trained on `{r["family"]}`'
    lines.append(
      f'| {over} | {summ["train_seeds"]} | {fmt(summ["median_limit_ratio"])} | '
      f'{fmt(summ["default_limit_ratio"])} | {worst["body"]} {fmt(summ["worst_limit_ratio"])} | '
      f'{fmt(summ["train_wall_s"], 0)} | `{r["records"]}` |'
    )
  return lines


def with_block(readme, block):
  if BEGIN not in readme or END not in readme:
    raise SystemExit(f'error: {README} has no results block ({BEGIN!r} ... {END!r})')
  head, rest = readme.split(BEGIN, 1)
  return head + block + rest.split(END, 1)[1]


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument('--check', action='store_true', help='exit 1 where the README block or docs/results.md is stale')
  a = p.parse_args(argv)
  with open(README) as f:
    readme = f.read()
  want = {README: with_block(readme, readme_block()), RESULTS: results_page()}
  stale = []
  for path, text in want.items():
    old = open(path).read() if os.path.isfile(path) else None
    if old != text:
      stale.append(os.path.relpath(path, ROOT))
      if not a.check:
        with open(path, 'w') as f:
          f.write(text)
  if a.check and stale:
    print(f'stale: {", ".join(stale)} (run python benchmarks/summary.py)', file=sys.stderr)
    return 1
  print(f'{"rewrote" if stale else "unchanged"}: {", ".join(stale) or "README.md, docs/results.md"}')
  return 0


if __name__ == '__main__':
  sys.exit(main())
