"""What ``rlt resume`` runs and writes (:mod:`rlt_bringup.resume` checks and prepares): the continuation as a new
bag segment, and the results of the whole folder, the resumed run read over all its segments and the folder's
other runs as their bags and histories left them, so a resume never drops another run's results.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rlt_analysis.history import StepHistory
from rlt_bringup.case import Case, RunConfig
from rlt_bringup.resume import RUNNER_KEYS, Prepared, describe, prepare, segments
from rlt_common.errors import RltError


def merged_history(prep: Prepared, h: StepHistory) -> StepHistory:
    """The whole test's per-step history: the record's up to the point, the continuation's after it."""
    i = prep.point.step
    for k in range(1, i + 1):
        row = prep.read.steps[k]
        h.target[k] = row.target
        h.record(k, row.force, row.displacement, row.velocity, row.attempts, row.error, row.flagged,
                 row.force_time)
    return h


def check_space(out: Path, prep: Prepared) -> None:
    """Refuse a resume whose segment would not fit in ``out``'s file system: the run's bag estimate less what its
    segments hold already (one line, exit 2, as ``rlt run``'s check).

    Raises:
        ConfigError: naming the folder, what is needed and what is free.
    """
    import shutil

    from rlt_bringup.budget import estimate_bag_bytes, human_bytes
    from rlt_common.errors import ConfigError
    held = sum(f.stat().st_size for b in prep.bags for f in b.rglob('*') if f.is_file())
    need = int(max(0, estimate_bag_bytes(prep.rc, 'mcap') - held) * 1.05) + (16 << 20)
    free = shutil.disk_usage(out).free
    if free < need:
        raise ConfigError(str(out), '', f'the rest of run {prep.rc.label} needs about {human_bytes(need)} of bag, and '
                          f'only {human_bytes(free)} are free there')


def other_runs(out: Path, case: Case, runs: Mapping[str, list[Path]], skip: str
               ) -> tuple[dict[str, RunConfig], dict[str, StepHistory]]:
    """The folder's runs but ``skip``, as their last segment's configuration (``params/<tag>.run_config.json``)
    and their ``histories/<run>.csv`` left them, with the facts ``metrics.json`` had of them; a run whose files
    cannot be read is left out (its bags stay, ``rlt report`` reads them)."""
    try:
        old = json.loads((out / 'metrics.json').read_text()).get('runs', {})
    except (OSError, ValueError, AttributeError):
        old = {}
    configs: dict[str, RunConfig] = {}
    hists: dict[str, StepHistory] = {}
    for label, bags in runs.items():
        csv, cfg = out / 'histories' / f'{label}.csv', out / 'params' / f'{bags[-1].name}.run_config.json'
        if label == skip or not csv.is_file() or not cfg.is_file():
            continue
        try:
            doc = json.loads(cfg.read_text())
            settings = {n: {k: v for k, v in p.items() if k not in RUNNER_KEYS} for n, p in doc['parameters'].items()}
            rc = case.run_config(label, clock=str(doc['clock']), settings=settings)
            h = StepHistory.read_csv(csv, label)
        except (RltError, OSError, ValueError, KeyError, TypeError, AttributeError):
            continue
        h.info = dict(old.get(label) or {}, bag=str(bags[-1]), bags=[str(b) for b in bags])
        configs[label], hists[label] = rc, h
    return configs, hists


def resume_hint(out: Path, rc: RunConfig, h: StepHistory) -> str:
    """What the summary of a stopped run says about going on ('' for a finished or unrecorded one)."""
    done = h.completed_steps
    if not h.info.get('bag') or done >= h.total_steps:
        return ''
    from rlt_restart_module.params import config_from_params
    from rlt_restart_module.resume import refusal
    why = refusal(rc.method, config_from_params(rc.restart_params))
    if why:
        return f'{rc.label}: this run cannot be resumed: {why}'
    if done < 1:
        return f'{rc.label}: no step was accepted: start it again with rlt run'
    return f'{rc.label}: stopped after step {done}/{h.total_steps}; to go on: rlt resume {shlex.quote(str(out))} ' \
           f'--run {rc.label}'


def resume_command(out: Path, run: str | None, allow: list[str], sets: list[str], quiet: bool) -> int:
    """``rlt resume``: prepare, run the continuation as a new segment, write the whole test's results."""
    import os

    from rlt_bringup.graph import dds_environment, explicit_domain, run_graph
    from rlt_bringup.isolation import claim_domain, lock_results, new_session
    from rlt_bringup.results import write_results, writing
    from rlt_common.stopping import StopSignals
    os.environ.update(dds_environment())
    signals = StopSignals(prog='rlt', interrupt_after=1).install()
    t0 = time.perf_counter()
    locks: list[Any] = []
    try:
        from rlt_analysis.report import figures_wanted
        figures_wanted()  # a bad RLT_REPORT_FIGURES is refused before anything runs, not after the test
        prep = prepare(out, run, allow, sets)
        label = prep.rc.label
        owner = {'command': 'resume', 'case': prep.rc.case_name, 'runs': label, 'pid': os.getpid(),
                 'out': str(out.resolve()), 'started': time.time()}
        check_space(out, prep)
        results_lock = lock_results(out, owner)  # a run or a resume writing it: refused, naming it
        locks.append(results_lock)
        for line in describe(prep):
            print(f'rlt: {line}', file=sys.stderr, flush=True)
        claim = claim_domain(explicit_domain(), owner)
        locks.append(claim)
        session = new_session()
        owner.update(domain=claim.domain, session=f'{session:#018x}')
        results_lock.update(owner)
        claim.lock.update(owner)
        (out / 'params').mkdir(parents=True, exist_ok=True)
        prep.point.write(Path(prep.resume['point_file']))
        signals.interrupt_after = 0
        try:
            h = run_graph(prep.rc, out, show_progress=not quiet, domain=claim.domain, session=session,
                          signals=signals, resume=prep.resume)
        finally:
            signals.interrupt_after = 3
        if signals.exit_now:
            raise KeyboardInterrupt
        bags = [*prep.bags, Path(h.info['bag'])]
        h.info['bags'] = [str(b) for b in bags]
        h.info['resume'] = prep.resume
        h = merged_history(prep, h)
        print(f'rlt: {label}: {h.completed_steps}/{h.total_steps} steps, this segment in {h.info["wall_time_s"]:.1f} s '
              'wall' + (f' -- ABORTED: {h.info["reason"]}' if h.info.get('aborted') else ''), file=sys.stderr,
              flush=True)
        writing(out / 'histories' / f'{label}.csv', h.write_csv, out / 'histories' / f'{label}.csv')
        interrupted = signals.first
        from rlt_bringup.case import load_case
        case = load_case(prep.rc.case_path)
        configs, hists = other_runs(out, case, segments(out), label)
        order = [r for r in case.runs if r in configs or r == label] + [r for r in configs if r not in case.runs]
        configs[label], hists[label] = prep.rc, h
        if label not in order:
            order.append(label)
        metrics, failure = write_results('run', prep.rc.case_name, prep.rc.case_path,
                                         {r: configs[r] for r in order}, {r: hists[r] for r in order}, out,
                                         interrupted, t0)
        if h.info.get('aborted') or interrupted:
            print(f'rlt: {label}: stopped at step {h.completed_steps}; to go on: rlt resume {out} --run {label}',
                  file=sys.stderr)
            return 130 if interrupted else 1
        return 1 if failure else 0
    except RltError as exc:
        print(f'rlt resume: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        where = f'{exc.filename}: ' if exc.filename else ''
        print(f'rlt resume: error: {where}{exc.strerror or exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('rlt resume: interrupted', file=sys.stderr)
        return 130
    finally:
        for lock in locks:
            lock.release()
