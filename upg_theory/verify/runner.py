"""Run the verification suite: cases -> executor -> per-case files -> results.json + REPORT.md.

Every case is a pure function of ``(kind, params, mdp payload, seed)``; seeds come from
``SeedSequence(--seed).spawn`` in suite order, so a run is reproducible and independent of
``--jobs`` and of the executor. Each finished case is written atomically to ``cases/<id>.json``;
``--resume`` reuses those whose specification hash matches. ``results.json`` holds no timings
(they go to ``timings.json``), so the same seed gives a byte-identical ``results.json``.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import CaseError, UserInputError
from ..jsonio import dumps, ensure_writable_dir, write_text_atomic
from .executors import SerialExecutor, make_executor

__all__ = ["Case", "run_cases", "run_verify", "INTERRUPT_AFTER_ENV"]

#: Testing aid: raise KeyboardInterrupt after this many cases have finished (simulates Ctrl-C).
INTERRUPT_AFTER_ENV = "UPG_THEORY_INTERRUPT_AFTER"


@dataclass(frozen=True)
class Case:
    """One independent unit of work of the audit.

    Attributes
    ----------
    id : str
        Stable, unique, file-name safe (``kind.mdp.detail``).
    kind : str
        Key of :data:`upg_theory.verify.cases.CASE_KINDS`.
    params : dict
        JSON-ready parameters.
    mdp : str or None
        Name of the suite MDP the case runs on.
    """

    id: str
    kind: str
    params: dict = field(default_factory=dict)
    mdp: str | None = None


def _spec_hash(case: Case, mdp_digest: str | None, seed_state) -> str:
    blob = json.dumps({"id": case.id, "kind": case.kind, "params": case.params, "mdp": mdp_digest,
                       "seed": seed_state}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def mdp_digest(payload: dict) -> str:
    """A content hash of an MDP payload (P, r, rho, gamma, theta)."""
    h = hashlib.sha256()
    for key in sorted(payload):
        v = payload[key]
        h.update(key.encode())
        h.update(np.ascontiguousarray(np.asarray(v, dtype=np.float64)).tobytes())
    return h.hexdigest()[:16]


def _progress(total: int, desc: str, quiet: bool):
    """A tqdm bar on a terminal (optional extra ``progress``); None when quiet or not a TTY."""
    if quiet or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, unit="case", leave=False, file=sys.stderr)


def _in_completion_order(executor, todo, payloads):
    """Yield ``(item, finished future)`` for every case of ``todo``.

    In-process execution runs one case at a time, so that each finished case is written before
    the next starts (an interrupt then loses at most the running case); pools get every case at
    once and report them as they complete. Unfinished futures are cancelled on exit.
    """
    from .cases import execute

    def submit(item):
        case, ss = item[0], item[1]
        return executor.submit(execute, case.kind, case.params,
                               payloads.get(case.mdp) if case.mdp else None, ss)

    if isinstance(executor, SerialExecutor):
        for item in todo:
            yield item, submit(item)
        return
    futures = {submit(item): item for item in todo}
    try:
        for fut in cf.as_completed(futures):
            yield futures[fut], fut
    finally:
        for fut in futures:
            fut.cancel()


def run_cases(cases: list[Case], payloads: dict, seed: int, out: Path, *, jobs: int = 1,
              scheduler: str | None = None, resume: bool = False, quiet: bool = True,
              desc: str = "cases") -> tuple[dict, dict]:
    """Execute ``cases`` and return ``(results by id, seconds by id)``.

    Finished cases are written to ``out/cases/<id>.json`` as they complete.
    """
    case_dir = out / "cases"
    case_dir.mkdir(parents=True, exist_ok=True)
    seeds = np.random.SeedSequence(seed).spawn(len(cases))
    digests = {name: mdp_digest(p) for name, p in payloads.items()}
    results: dict = {}
    timings: dict = {}
    todo = []
    for case, ss in zip(cases, seeds):
        h = _spec_hash(case, digests.get(case.mdp), [ss.entropy, list(ss.spawn_key)])
        path = case_dir / f"{case.id}.json"
        if resume and path.exists():
            try:
                stored = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError):
                stored = None
            if stored and stored.get("spec_hash") == h:
                results[case.id] = stored["result"]
                timings[case.id] = stored.get("seconds", 0.0)
                continue
        todo.append((case, ss, h, path))

    stop_after = int(os.environ.get(INTERRUPT_AFTER_ENV, "0") or 0)
    bar = _progress(len(todo), desc, quiet)
    executor = make_executor(jobs, scheduler)
    finished = 0
    try:
        for (case, ss, h, path), fut in _in_completion_order(executor, todo, payloads):
            try:
                result, seconds = fut.result()
            except Exception as exc:  # a bug in a case, not bad input: keep the others' files
                raise CaseError(case.id, exc) from exc
            result = json.loads(dumps(result, indent=None))  # canonical JSON-ready form
            write_text_atomic(path, dumps({"spec_hash": h, "id": case.id, "seconds": seconds,
                                           "result": result}))
            results[case.id] = result
            timings[case.id] = seconds
            finished += 1
            if bar is not None:
                bar.update(1)
            if stop_after and finished >= stop_after:
                raise KeyboardInterrupt
    finally:
        if bar is not None:
            bar.close()
        executor.shutdown(wait=True, cancel_futures=True)
    return {c.id: results[c.id] for c in cases}, timings


def _versions() -> dict:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for pkg in ("upg-theory", "numpy", "scipy", "sympy", "cvxpy", "matplotlib"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = None
    return out


def _figures_stage(out: Path, mdps: dict, args) -> list[Path]:
    """Regenerate the paper's heatmaps and the exact-data figures into ``out/figures``."""
    from figures.runner import figure_names, run_figures

    first = next(iter(mdps))
    names = (["fig1", "fig2", "fig6", "fig7", "bias", "tightness"] if args.quick
             else figure_names())
    bar = _progress(len(names), "figures", args.quiet)
    written: list[Path] = []
    try:
        for name in names:
            written += run_figures(out=out / "figures", only=[name],
                                   formats="png" if args.quick else "png,pdf",
                                   grid=60 if args.quick else 200,
                                   mdp_path=str(out / "mdps" / f"{first}.npz"), seed=args.seed)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return written


def run_verify(args) -> int:
    """The ``upg-theory verify`` command (see :mod:`upg_theory.cli`). Returns the exit code."""
    from . import report, suite

    if args.jobs < 1:
        raise UserInputError(f"--jobs is {args.jobs}, expected at least 1")
    if args.seed < 0:
        raise UserInputError(f"--seed is {args.seed}, expected a non-negative integer")
    # ---- inputs first: every bad-input error happens before any file or folder is written
    mdps = suite.build_mdps(seed=args.seed, quick=args.quick, files=args.mdp)
    out = ensure_writable_dir(args.out)
    cases = suite.build_cases(mdps, quick=args.quick, out_dir=out / "counterexamples")
    payloads = {name: suite.payload(m) for name, m in mdps.items()}
    t0 = time.perf_counter()
    try:
        results, timings = run_cases(cases, payloads, args.seed, out, jobs=args.jobs,
                                     scheduler=args.scheduler, resume=args.resume,
                                     quiet=args.quiet, desc="cases")
    except KeyboardInterrupt:
        print("upg-theory: interrupted; finished cases are kept in "
              f"{out / 'cases'} (rerun with --resume)", file=sys.stderr)
        return 130
    suite.save_mdps(mdps, out / "mdps")
    figure_files = _figures_stage(out, mdps, args)
    summary = report.summarise(results, mdps)
    doc = {"meta": {"seed": args.seed, "quick": bool(args.quick), "versions": _versions(),
                    "mdps": {n: suite.describe(m) for n, m in mdps.items()},
                    "cases": [c.id for c in cases],
                    "figures": sorted(p.name for p in figure_files)},
           "summary": summary, "cases": results}
    write_text_atomic(out / "results.json", dumps(doc))
    findings = report.proof_findings(results)
    write_text_atomic(out / "findings.json", dumps(findings))
    write_text_atomic(out / "timings.json", dumps({"total_seconds": time.perf_counter() - t0,
                                                    "cases": timings}))
    write_text_atomic(out / "REPORT.md", report.render_markdown(doc, out))
    print(report.render_terminal(summary))
    print(f"\nreport: {out / 'REPORT.md'}")
    return 1 if report.inconsistent(summary) else 0
